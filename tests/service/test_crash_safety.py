"""Crash safety: SIGKILL at random moments, truncated and corrupted files.

Part of the storage contract: the SIGKILL trials and the corrupt blobs run on each store
(embedded, and PostgreSQL when a server is given: tests/service/store_support.py)."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from service_support import small_config
from store_support import corrupt_blob

from service import Run
from service.errors import CorruptFile
from service.storage.location import StoreLocation

WORKER = Path(__file__).with_name("crash_worker.py")


def kill_trials(where: StoreLocation, trials: int, seed: int, learner: str = "dqn") -> None:
    rng = np.random.default_rng(seed)
    run_id = "new"
    env = {**os.environ, "PYTHONPATH": f"{WORKER.parent}{os.pathsep}{os.getcwd()}"}
    for trial in range(trials):
        child = subprocess.Popen([sys.executable, str(WORKER), str(where.data_dir), run_id,
                                  str(trial), learner, where.database or ""],
                                 stdout=subprocess.PIPE, text=True, env=env)
        assert child.stdout is not None
        run_id = child.stdout.readline().strip()
        assert run_id, f"trial {trial}: the worker did not start"
        time.sleep(float(rng.uniform(0.05, 1.5)))
        child.send_signal(signal.SIGKILL)
        child.wait()
        run = Run.open(where, run_id)  # verifies the newest checkpoint's digest
        newest = run.checkpoints()[-1]
        assert run.digest() == newest.digest and run.frame == newest.frame
        st = run.storage
        for row in [*st.blocks.values(), *st.weights.values(), *st.checkpoints.values()]:
            st.read_blob(row.file)  # every blob a row names is whole (CorruptFile otherwise)
        for j in st.blocks:  # every visible block is whole
            assert len(st.read_block(j)["frame"]) == run.config.block_size
        if not where.clustered:
            assert not list(st.root.rglob("*.tmp"))
        run.step(60)
        assert run.frame == newest.frame + 60 or run.restores()
        run.close()


def test_sigkill_inside_the_commit_leaves_the_previous_checkpoint(
        store: StoreLocation) -> None:
    """Killed after every row and blob of checkpoint 300 was written, before COMMIT."""
    env = {**os.environ, "PYTHONPATH": f"{WORKER.parent}{os.pathsep}{os.getcwd()}"}
    child = subprocess.Popen([sys.executable, str(WORKER.with_name("commit_kill_worker.py")),
                              str(store.data_dir), store.database or ""],
                             stdout=subprocess.PIPE, text=True, env=env)
    assert child.stdout is not None
    run_id, _ = child.stdout.readline().split()
    assert child.stdout.readline().strip() == "in-commit"
    child.send_signal(signal.SIGKILL)
    child.wait()
    run = Run.open(store, run_id)
    try:
        assert run.frame == 200 and [c.frame for c in run.checkpoints()] == [0, 100, 200]
        assert run.digest() == run.checkpoints()[-1].digest
        db = run.storage.db
        assert db.rows("SELECT frame FROM runs WHERE id=?", (run_id,)) == [(200,)]
        named = {r.file.path for r in [*run.storage.blocks.values(),
                                       *run.storage.weights.values(), *run.checkpoints()]}
        if store.clustered:  # nothing of the killed transaction is there
            stored = {p for (p,) in db.rows("SELECT path FROM blobs WHERE run_id=?", (run_id,))}
        else:  # its files were removed as orphans on open
            root = run.storage.root
            stored = {f"{p.parent.name}/{p.name}" for p in root.glob("*/*")
                      if p.parent.name in ("blocks", "checkpoints", "weights")}
        assert stored == named
        run.step(150)
        assert run.frame == 350
    finally:
        run.close()


def test_sigkill_short(store: StoreLocation) -> None:
    kill_trials(store, trials=3, seed=1)


@pytest.mark.slow
def test_sigkill_ten_trials(store: StoreLocation) -> None:
    kill_trials(store, trials=12, seed=2)


@pytest.mark.slow
def test_sigkill_ten_trials_sac_with_priorities(store: StoreLocation) -> None:
    """SAC's float actions, its three optimizers and the priorities survive SIGKILL too."""
    kill_trials(store, trials=12, seed=3, learner="sac")


def test_truncated_newest_checkpoint_is_named_and_older_ones_stay_usable(
        store: StoreLocation) -> None:
    run = Run.create(small_config(), store)
    run.step(300)
    expected = {c.frame: c.digest for c in run.checkpoints()}
    run.close()
    newest = run.checkpoints()[-1]
    name = corrupt_blob(store, run.id, newest.file.path, keep_bytes=newest.file.bytes // 2)
    with pytest.raises(CorruptFile, match=re.escape(name)) as err:
        Run.open(store, run.id)
    assert "truncated" in str(err.value)
    again = Run.open(store, run.id, at_frame=200)
    assert again.frame == 200 and again.digest() == expected[200]
    again.step(150)
    assert again.frame == 350
    again.close()


def test_corrupt_block_stops_only_the_restores_that_need_it(store: StoreLocation) -> None:
    run = Run.create(small_config(replay_capacity=200), store)
    run.step(600)
    expected = {c.frame: c.digest for c in run.checkpoints()}
    block = run.storage.blocks[2]  # frames [100, 200): needed to go back to frame 300
    name = corrupt_blob(store, run.id, block.file.path, flip_at=block.file.bytes // 2)
    live = run.digest()
    with pytest.raises(CorruptFile, match=re.escape(name)) as err:
        run.restore(300)
    assert "do not match the recorded SHA-256" in str(err.value)
    assert run.digest() == live and run.frame == 600  # nothing changed
    report = run.restore(500)  # needs blocks 4 and 5 only
    assert report.checkpoint_frame == 500 and run.digest() == expected[500]
    run.close()


def test_run_killed_during_creation_is_reported(store: StoreLocation) -> None:
    from service.errors import NotFound
    from service.storage import Storage

    Storage.create(store, "half", "CartPole-v1", small_config().model_dump_json()).close()
    with pytest.raises(NotFound, match="run half has no durable checkpoint"):
        Run.open(store, "half")

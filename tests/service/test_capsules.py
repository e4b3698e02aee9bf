"""A run's violation capsules in its storage (real MuJoCo, real SQLite): each re-simulates bit
for bit from its stored first state; a corrupt file is named; the newest capsule_max are kept
within their share of the retention budget."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from scenes import THINWALL_ID
from scenes.thinwall import WALL_X
from service import Run
from service.capsule.replay import load, replay
from service.cli import main
from service.errors import CapsuleNotFound, CorruptFile
from service.storage.capsules import BUDGET_SHARE, CAPSULE_DIR, capsule_bytes
from service.storage.location import StoreLocation
from service.storage.queries import read_violations
from service.storage.sql import Database

FAST = dict(on_violation="alert", learning_starts=10**6)  # act only: no training cost
TIGHT = {"energy_tol_j": 1e-6}  # Hopper: an energy violation nearly every step


def _db(run: Run) -> Database:
    """The run's SQLite file read afresh (a closed run's connection is gone)."""
    return StoreLocation(run.storage.data_dir).store_rows()


def _capsuled(run: Run) -> list[tuple[int, str, str]]:
    """(violation id, detector, file path) of each stored capsule row, oldest first."""
    return [(int(i), d, p) for i, d, p in _db(run).rows(
        "SELECT c.violation_id, v.detector, c.path FROM capsules c JOIN violations v ON "
        "v.id = c.violation_id WHERE c.run_id=? ORDER BY c.violation_id", (run.id,))]


def test_thinwall_crossing_capsule_is_stored_and_replays_bit_for_bit(
        make_run: Callable[..., Run], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    run = make_run(env_id=THINWALL_ID, seed=0, **FAST)
    run.step(600)
    run.close()
    crossings = [r for r in _capsuled(run) if r[1] == "tunnelling"]
    assert crossings, "600 random frames on ThinWall-v0 made no stored tunnelling capsule"
    stored = load(tmp_path / "data", run.id, crossings[0][0])
    c = stored.capsule
    assert any(v.detector == "tunnelling" for v in c.violations)
    x = c.states[:, 1]  # QPOS[0] follows TIME
    assert x[c.at] < WALL_X < x[c.at + 1]  # the violating step crossed the wall
    assert stored.row.steps == c.steps and stored.row.frame == c.frame
    report = replay(stored)
    assert report.mismatch is None, report.line()
    assert main(["capsule", run.id, str(crossings[0][0]), "--data-dir",
                 str(tmp_path / "data")]) == 0
    assert f"all {c.steps} states identical bit for bit" in capsys.readouterr().out


def test_at_most_capsule_max_are_kept_the_newest_and_replay(
        make_run: Callable[..., Run], tmp_path: Path) -> None:
    run = make_run(env_id="Hopper-v5", guard_profile=TIGHT, capsule_max=3, **FAST)
    run.step(250)  # block_size 100: two commits and their retention
    run.close()
    rows = _capsuled(run)
    files = {p for _, _, p in rows}
    assert len(files) == 3
    assert sorted((run.storage.root / CAPSULE_DIR).iterdir()) == \
        sorted(run.storage.root / p for p in files)  # no file left without a row
    stored = read_violations(_db(run), run.id)
    every = [v.id for v in stored]
    assert len(every) > 10
    newest_steps = sorted({v.frame for v in stored})[-3:]
    assert sorted({load(tmp_path / "data", run.id, i).capsule.frame for i, _, _ in rows}) \
        == newest_steps
    assert replay(load(tmp_path / "data", run.id, rows[-1][0])).mismatch is None
    with pytest.raises(CapsuleNotFound, match=f"violation_id={every[0]}.*no capsule stored"):
        load(tmp_path / "data", run.id, every[0])
    with pytest.raises(CapsuleNotFound, match="violation_id=999999.*no such violation"):
        load(tmp_path / "data", run.id, 999_999)


def test_capsules_count_against_the_retention_budget(make_run: Callable[..., Run]) -> None:
    budget = 1 << 16
    run = make_run(env_id="Hopper-v5", guard_profile=TIGHT, capsule_max=1000,
                   retention_bytes=budget, **FAST)
    run.step(250)
    held = capsule_bytes(run.storage.db, run.id)
    assert 0 < held <= budget * BUDGET_SHARE
    assert run.storage.total_bytes() >= held
    newest = max(v.id for v in run.violations() if v.frame < run.frame - 10)
    assert newest in {i for i, _, _ in _capsuled(run)}


def test_a_corrupt_capsule_file_is_named(make_run: Callable[..., Run], tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    run = make_run(env_id="Hopper-v5", guard_profile=TIGHT, capsule_max=2, **FAST)
    run.step(120)
    run.close()
    vid, _, rel = _capsuled(run)[-1]
    path = run.storage.root / rel
    data = bytearray(path.read_bytes())
    data[-1] ^= 1
    path.write_bytes(bytes(data))
    with pytest.raises(CorruptFile, match="do not match the recorded SHA-256") as caught:
        load(tmp_path / "data", run.id, vid)
    assert caught.value.path == str(path)
    assert main(["capsule", run.id, str(vid), "--data-dir", str(tmp_path / "data")]) == 2
    assert str(path) in capsys.readouterr().err


@pytest.mark.slow  # about 20 s: 101 commits, each fsyncing its checkpoint and capsule files
def test_ten_thousand_violations_stay_within_budget_and_keep_the_newest(
        make_run: Callable[..., Run]) -> None:
    budget = 1 << 17
    # a velocity limit Hopper-v5 exceeds nearly every step: a violation a frame
    run = make_run(env_id="Hopper-v5", guard_profile={"velocity_scale": 0.001},
                   capsule_max=10, retention_bytes=budget, **FAST)
    run.step(99)
    assert not (run.storage.root / CAPSULE_DIR).exists()  # queued until the first commit
    run.step(10_101 - 99)
    run.commit_checkpoint("test")
    db = _db(run)
    assert db.rows("SELECT COUNT(*) FROM violations WHERE run_id=?",
                   (run.id,))[0][0] >= 10_000
    assert capsule_bytes(db, run.id) <= budget * BUDGET_SHARE
    assert run.storage.total_bytes() <= budget
    rows = _capsuled(run)
    on_disk = sorted(p.name for p in (run.storage.root / CAPSULE_DIR).iterdir())
    assert on_disk == sorted({Path(p).name for _, _, p in rows})  # nothing else written
    kept = sorted({load(run.storage.data_dir, run.id, i).capsule.frame for i, _, _ in rows})
    # the newest: the violating steps just before the last 10 (whose windows are still open)
    assert kept[-1] >= run.frame - 12 and kept == list(range(kept[0], kept[-1] + 1))

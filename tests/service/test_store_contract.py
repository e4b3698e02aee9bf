"""The storage contract beyond restores and crashes (those: test_restore_exact.py,
test_restore_paper.py, test_crash_safety.py): what every store does the same, on each store
(`store`: embedded, and PostgreSQL when a server is given). A run is held by one process at a
time; the API's read-only views, `simguard runs`, the daemon's records, capsules and deleting a
run read and write the same facts whichever store holds them."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError
from service_support import small_config
from store_support import forget_store, new_store

from scenes import THINWALL_ID
from service import Run
from service.api.store_queries import StoreView
from service.capsule.replay import load, replay
from service.daemon.registry import Registry
from service.errors import Conflict, NotFound, RunNotFound
from service.runs_table import list_runs
from service.settings import Settings
from service.storage import Storage
from service.storage.delete import delete_run
from service.storage.location import StoreLocation


def test_a_run_is_held_by_one_storage_at_a_time(store: StoreLocation) -> None:
    run = Run.create(small_config(), store)
    try:
        with pytest.raises(Conflict, match="open in another process"):
            Storage.open(store, run.id)
    finally:
        run.close()
    for _ in range(30):  # released by close, at once: a reopen right after never collides
        storage, _, _ = Storage.open(store, run.id)
        storage.close()


def test_an_unknown_run_is_not_found(store: StoreLocation) -> None:
    Run.create(small_config(), store).close()
    with pytest.raises(NotFound, match="'nope' not found"):
        Run.open(store, "nope")


def test_the_read_views_show_what_the_run_committed(store: StoreLocation) -> None:
    run = Run.create(small_config(), store)
    view = StoreView(store)
    before = view.version()
    run.step(300)
    assert view.version() != before  # the API's ETags follow the worker's commits
    run.restore(150)
    run.step(60)
    run.close()  # a `close` checkpoint at the frame it stopped
    digests = [(c.frame, c.digest) for c in run.checkpoints()]
    st = run.storage
    stored = sum(r.file.bytes for r in [*st.checkpoints.values(), *st.blocks.values(),
                                        *st.weights.values()])
    env_id, config, frame = view.run_row(run.id) or ("", "", -1)
    assert env_id == "CartPole-v1" and frame == run.frame and '"seed":3' in config
    assert [(c["frame"], c["digest"]) for c in view.checkpoints(run.id)] == digests
    count, lo, hi, newest = view.checkpoint_summary(run.id)
    assert (count, lo, hi, newest) == (len(digests), digests[0][0], digests[-1][0],
                                       digests[-1][1])
    assert view.storage_bytes(run.id) == stored
    assert view.restore_counts() == {run.id: 1} and view.restore_count(run.id) == 1
    assert [r.target_frame for r in view.restores(run.id)] == [150]
    listed = list_runs(store)
    assert [(r.id, r.frame, r.checkpoints, r.restores, r.state) for r in listed] == \
        [(run.id, run.frame, len(digests), 1, "closed")]


def test_the_daemons_records(store: StoreLocation) -> None:
    registry = Registry(store)
    try:
        registry.add("r1", 1000, 1 << 20)
        registry.set_state("r1", "running")
        registry.set_status("r1", {"frame": 42})
        registry.add_samples("r1", [{"frame": f, "episode": 0, "episode_return": None,
                                     "loss": 0.5, "epsilon": 1.0, "fps": 10.0, "t": 1.0}
                                    for f in (10, 20, 30)])
        registry.truncate_samples("r1", 20)
        rec = registry.get("r1")
        assert (rec.state, rec.status, rec.total_frames) == ("running", {"frame": 42}, 1000)
        assert [s["frame"] for s in registry.samples("r1", -1, 10)] == [10, 20]
        assert [r.id for r in registry.all()] == ["r1"]
        registry.delete("r1")
        with pytest.raises(RunNotFound):
            registry.get("r1")
        assert registry.samples("r1", -1, 10) == []
        if store.clustered:  # one owner per database (beside the embedded store: per data dir)
            with pytest.raises(Conflict, match="in use by another simguard daemon"):
                Registry(store)
    finally:
        registry.close()
    Registry(store).close()  # released with its connection


def test_delete_removes_every_row_and_blob(store: StoreLocation) -> None:
    keep = Run.create(small_config(seed=1), store)
    keep.step(120)
    keep.close()
    run = Run.create(small_config(), store)
    run.step(250)
    run.close()
    assert delete_run(store, run.id) > 0
    assert [r.id for r in list_runs(store)] == [keep.id]
    with pytest.raises(NotFound):
        Run.open(store, run.id)
    db = store.store_rows()
    try:
        tables = ["checkpoints", "blocks", "weights", "metrics", "episodes"]
        if store.clustered:
            tables.append("blobs")
        for table in tables:
            assert db.rows(f"SELECT COUNT(*) FROM {table} WHERE run_id=?", (run.id,)) == [(0,)]
            assert db.rows(f"SELECT COUNT(*) FROM {table} WHERE run_id=?", (keep.id,))[0][0]
    finally:
        db.close()
    assert not store.run_dir(run.id).exists()
    again = Run.open(store, keep.id)  # the other run is whole
    again.step(10)
    again.close()


def test_a_capsule_is_stored_read_and_replayed(store: StoreLocation) -> None:
    run = Run.create(small_config(env_id=THINWALL_ID, seed=0, on_violation="alert",
                                  learning_starts=10**6), store)
    run.step(600)
    run.close()
    db = store.store_rows()
    try:
        ids = [i for (i,) in db.rows("SELECT id FROM violations WHERE run_id=? AND "
                                     "detector='tunnelling' ORDER BY id", (run.id,))]
    finally:
        db.close()
    view = StoreView(store)
    row = next(view.capsule(run.id, i) for i in ids
               if _has_capsule(view, run.id, i))
    capsule = view.capsule_file(run.id, row)
    assert any(v.detector == "tunnelling" for v in capsule.violations)
    assert len(view.capsule_bytes(run.id, row)) == row.file.bytes
    stored = load(store, run.id, row.violation_id)
    assert replay(stored).mismatch is None


def _has_capsule(view: StoreView, run_id: str, violation_id: int) -> bool:
    try:
        view.capsule(run_id, violation_id)
    except NotFound:
        return False
    return True


def test_the_database_setting_selects_the_cluster_store(tmp_path: Path) -> None:
    assert Settings(data_dir=tmp_path).store == StoreLocation(tmp_path)
    url = "postgresql://simguard@127.0.0.1:5432/simguard"
    assert Settings(data_dir=tmp_path, database=url).store == StoreLocation(tmp_path, url)
    assert not Settings(data_dir=tmp_path, database="").store.clustered
    with pytest.raises(ValidationError, match=r"database='mysql://me@host/db': must be a "
                                              r"postgresql:// URL"):
        Settings(data_dir=tmp_path, database="mysql://me@host/db")


def test_a_bad_database_url_is_reported_without_its_password(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from service.cli import main

    assert main(["serve", "--port", "0", "--data-dir", str(tmp_path / "d"), "--database",
                 "mysql://me:hunter2@host/db"]) == 2
    err = capsys.readouterr().err
    assert "database='mysql://me:***@host/db': must be a postgresql:// URL" in err
    assert "hunter2" not in err
    assert not (tmp_path / "d").exists()


def test_the_command_line_on_each_store(store: StoreLocation,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    from service.cli import main

    where = ["--data-dir", str(store.data_dir)]
    if store.database is not None:
        where += ["--database", store.database]
    assert main(["train", "CartPole-v1", "--frames", "250", "--replay-capacity", "400",
                 "--block-size", "100", "--hidden-sizes", "16", "--learning-starts", "50",
                 "--batch-size", "16", *where]) == 0
    run_id = capsys.readouterr().out.split()[1]
    assert main(["restore", run_id, "--frame", "150", *where]) == 0
    assert f"restored run {run_id} to frame 100" in capsys.readouterr().out
    assert main(["runs", *where]) == 0
    assert capsys.readouterr().out.splitlines()[1].split()[:4] == [run_id, "CartPole-v1", "100",
                                                                   "closed"]


def test_serve_with_an_unreachable_database_says_so_and_creates_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import signal

    from service.cli import main

    handlers = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    try:
        assert main(["serve", "--port", "0", "--data-dir", str(tmp_path / "d"), "--database",
                     "postgresql://nobody:pw@127.0.0.1:1/simguard"]) == 2
    finally:
        signal.signal(signal.SIGINT, handlers[0])
        signal.signal(signal.SIGTERM, handlers[1])
    err = capsys.readouterr().err
    assert "database='postgresql://nobody:***@127.0.0.1:1/simguard': cannot connect" in err
    assert "pw" not in err.replace("postgresql", "")
    assert not (tmp_path / "d").exists()


@pytest.mark.postgres
def test_a_second_daemon_on_one_database_is_refused_before_it_binds(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import signal

    from service.cli import main

    where = new_store("postgres", tmp_path / "first")
    owner = Registry(where)  # what the first daemon holds while it runs
    handlers = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    try:
        assert main(["serve", "--port", "0", "--data-dir", str(tmp_path / "second"),
                     "--database", str(where.database), "--no-default-run"]) == 2
    finally:
        signal.signal(signal.SIGINT, handlers[0])
        signal.signal(signal.SIGTERM, handlers[1])
        owner.close()
        forget_store(where)
    assert "is in use by another simguard daemon" in capsys.readouterr().err
    assert not (tmp_path / "second").exists()

"""The daemon on the cluster store (`simguard serve --database postgresql://...`), as a process
under uvicorn: the API serves runs whose rows and blobs are in PostgreSQL (nothing of them in
the data directory), and after a SIGKILL of the daemon the next start lists every run and
resumes the training one from its newest durable checkpoint. Skips without a server
(SIMGUARD_TEST_POSTGRES; `.ci/postgres.sh` starts one)."""

from __future__ import annotations

import sys
from pathlib import Path

import httpx
import pytest
from api_support import free_port, start_daemon, tiny_run, wait_for

sys.path.insert(0, str(Path(__file__).parents[1] / "service"))
from store_support import forget_store, new_store

from service.runs_table import list_runs
from service.storage.location import StoreLocation

pytestmark = pytest.mark.postgres


def _checkpoints(where: StoreLocation, run_id: str) -> list[tuple[int, str]]:
    db = where.store_rows(read_only=True)
    try:
        return [(int(f), str(d)) for f, d in db.rows(
            "SELECT frame, digest FROM checkpoints WHERE run_id=? ORDER BY frame", (run_id,))]
    finally:
        db.close()


def test_daemon_on_postgres_serves_restarts_and_resumes(tmp_path: Path) -> None:
    where = new_store("postgres", tmp_path / "data")
    assert where.database is not None
    port = free_port()
    api = f"http://127.0.0.1:{port}/api/v1"
    proc = start_daemon(where.data_dir, port, "--database", where.database)
    try:
        ids = [httpx.post(f"{api}/runs", json=tiny_run(seed=s), timeout=30).json()["id"]
               for s in (7, 8)]
        httpx.post(f"{api}/runs/{ids[1]}/stop", timeout=60)
        wait_for(lambda: len(_checkpoints(where, ids[0])) >= 3, timeout=90)
        got = httpx.get(f"{api}/runs/{ids[0]}", timeout=5).json()
        assert got["state"] == "running" and got["checkpoints"]["count"] >= 3
        listed = httpx.get(f"{api}/runs/{ids[0]}/checkpoints", timeout=5).json()
        assert len(listed["checkpoints"]) >= 3
        assert all(c["digest"] and c["bytes"] > 0 for c in listed["checkpoints"])
        metrics = httpx.get(f"{api}/runs/{ids[0]}/metrics?since=-1&limit=100", timeout=5)
        assert metrics.status_code == 200
    finally:
        proc.kill()  # SIGKILL: no shutdown, no checkpoint
        proc.wait(10)
    try:
        assert not (where.data_dir / "simguard.db").exists()
        assert not (where.data_dir / "runs").exists()  # the blobs are in PostgreSQL
        assert {r.id for r in list_runs(where)} == set(ids)  # `simguard runs` reads them too
        cps = _checkpoints(where, ids[0])
        proc = start_daemon(where.data_dir, port, "--database", where.database)
        try:
            runs = {r["id"]: r for r in httpx.get(f"{api}/runs", timeout=10).json()["runs"]}
            assert set(runs) == set(ids) and runs[ids[1]]["state"] == "stopped"
            resumed = wait_for(lambda: (r := httpx.get(f"{api}/runs/{ids[0]}", timeout=5)
                                        .json())["resumed_from"] is not None
                               and r["state"] == "running" and r, timeout=90)
            # the newest durable checkpoint, or a newer one the killed worker committed
            # between the listing above and its own death
            assert resumed["resumed_from"] >= cps[-1][0]
            assert resumed["resumed_from"] in {f for f, _ in _checkpoints(where, ids[0])}
            wait_for(lambda: httpx.get(f"{api}/runs/{ids[0]}", timeout=5).json()["frame"]
                     > resumed["resumed_from"] + 100, timeout=60)
        finally:
            proc.terminate()
            proc.wait(60)
    finally:
        forget_store(where)

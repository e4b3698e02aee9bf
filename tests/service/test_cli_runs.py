"""`simguard runs` shows each run's state as the daemon records it (and its API shows it), not
the Run store's open/closed, and leaves out what the daemon deleted."""

from __future__ import annotations

import sqlite3
from pathlib import Path

from cli_support import simguard, wait_for
from fastapi.testclient import TestClient
from service_support import small_config

from service import Run
from service.api.app import create_app
from service.daemon.registry import Registry
from service.settings import Settings

RUNS = "/api/v1/runs"


def table_of(data: Path) -> dict[str, dict[str, str]]:
    """`simguard runs`, run id -> {column: cell}."""
    proc = simguard("runs", "--data-dir", str(data))
    assert proc.returncode == 0, proc.stderr
    head, *lines = proc.stdout.splitlines()
    names = head.split()
    rows = [dict(zip(names, line.split(None, len(names) - 1), strict=False)) for line in lines]
    return {r["run"]: r for r in rows}


def test_runs_shows_the_state_and_error_the_daemon_recorded(tmp_path: Path) -> None:
    data = tmp_path / "data"
    ids = []
    for seed in (1, 2, 3, 4):
        run = Run.create(small_config(seed=seed), data)
        run.step(120)
        run.close()
        ids.append(run.id)
    paused, failed, gone, own = ids
    registry = Registry(data)  # what the daemon's supervisor writes
    for run_id in (paused, failed, gone):
        registry.add(run_id, total_frames=None, memory_bytes=1)
    registry.set_state(paused, "paused")
    registry.set_state(failed, "failed", "worker exited with SIGKILL")
    registry.close()
    with sqlite3.connect(data / "daemon.db") as conn:  # an older daemon's delete: a tombstone
        conn.execute("UPDATE daemon_runs SET deleted=1 WHERE id=?", (gone,))
    rows = table_of(data)
    assert set(rows) == {paused, failed, own}
    assert rows[paused]["state"] == "paused"
    assert rows[failed]["state"] == "failed"
    assert rows[failed]["error"] == "worker exited with SIGKILL"
    assert rows[own]["state"] == "closed"  # a run the daemon never had: the store's own
    assert all(r["frame"] == "120" for r in rows.values())


def test_runs_shows_what_a_live_daemons_api_shows(tmp_path: Path) -> None:
    data = tmp_path / "data"
    body = small_config().model_dump(mode="json")
    settings = Settings(data_dir=data, default_run_env=None, max_concurrent_runs=2,
                        status_interval_s=0.2, memory_budget_bytes=1 << 30)
    with TestClient(create_app(settings)) as c:
        done = c.post(RUNS, json={**body, "total_frames": 200}).json()["id"]
        held = c.post(RUNS, json={**body, "seed": 5}).json()["id"]

        def state(run_id: str) -> str:
            return str(c.get(f"{RUNS}/{run_id}").json()["state"])

        wait_for(lambda: state(done) == "finished", timeout=120)
        wait_for(lambda: state(held) == "running", timeout=120)
        assert c.post(f"{RUNS}/{held}/pause").status_code == 200
        wait_for(lambda: state(held) == "paused")
        stopped = c.post(RUNS, json={**body, "seed": 6}).json()["id"]
        wait_for(lambda: state(stopped) in ("running", "pending"))
        assert c.post(f"{RUNS}/{stopped}/stop").status_code == 200
        wait_for(lambda: state(stopped) == "stopped", timeout=60)

        api = {r["id"]: r for r in c.get(RUNS).json()["runs"]}
        rows = table_of(data)  # read while the daemon holds the directory
        assert set(rows) == set(api) == {done, held, stopped}
        for run_id, run in api.items():
            assert rows[run_id]["state"] == run["state"], run_id
        assert rows[done]["frame"] == str(api[done]["frame"]) == "200"
        assert rows[held]["frame"] == str(api[held]["frame"])

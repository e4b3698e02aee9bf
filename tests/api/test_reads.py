"""Reads that need no training: probes, detectors, Prometheus text, ETag and 304."""

from __future__ import annotations

import sqlite3
from pathlib import Path

from api_support import tiny_run

from detectors import DETECTOR_ORDER


def test_probes_and_detectors(make_client) -> None:
    c = make_client()
    assert c.get("/healthz").json() == {"status": "ok"}
    assert c.get("/readyz").status_code == 200
    d = c.get("/api/v1/detectors").json()
    assert [x["name"] for x in d["detectors"]] == list(DETECTOR_ORDER)
    assert "Hopper-v5" in d["profiles"] and d["profiles"]["Hopper-v5"]["model"] == "Hopper-v5"
    page = c.get("/")
    assert page.status_code == 200 and "<html" in page.text.lower()


def test_a_created_run_is_listed_with_etag_and_304(make_client, tmp_path: Path) -> None:
    c = make_client(max_concurrent_runs=1)
    created = c.post("/api/v1/runs", json=tiny_run(seed=5, total_frames=10_000))
    assert created.status_code == 201
    run = created.json()
    assert run["checkpoints"]["count"] == 1 and run["oldest_restorable_frame"] == 0
    assert run["config"]["seed"] == 5 and run["storage_bytes"] > 0 and len(run["digest"]) == 64
    c.post(f"/api/v1/runs/{run['id']}/stop")
    first = c.get(f"/api/v1/runs/{run['id']}")
    tag = first.headers["etag"]
    again = c.get(f"/api/v1/runs/{run['id']}", headers={"If-None-Match": tag})
    assert again.status_code == 304 and again.headers["etag"] == tag and again.content == b""
    other = c.get(f"/api/v1/runs/{run['id']}", headers={"If-None-Match": '"stale"'})
    assert other.status_code == 200 and other.json()["state"] == "stopped"
    listed = c.get("/api/v1/runs").json()["runs"]
    assert [r["id"] for r in listed] == [run["id"]]
    text = c.get("/metrics").text
    rid = run["id"]
    # one series per run whatever its state; the state has its own, 1 for the one it is in
    assert f'simguard_run_frame{{run="{rid}"}} 0' in text.splitlines()
    assert f'simguard_run_fps{{run="{rid}"}} 0.0' in text.splitlines()
    assert not [ln for ln in text.splitlines()
                if ln.startswith(("simguard_run_frame", "simguard_run_fps")) and "state=" in ln]
    assert f'simguard_run_state{{run="{rid}",state="stopped"}} 1' in text
    assert f'simguard_run_state{{run="{rid}",state="running"}} 0' in text
    assert sum(ln.startswith(f'simguard_run_state{{run="{rid}"') for ln in text.splitlines()) == 6
    assert 'simguard_runs{state="stopped"} 1' in text
    assert (tmp_path / "data" / "runs" / run["id"]).is_dir()
    assert c.delete(f"/api/v1/runs/{run['id']}").status_code == 204
    assert c.get(f"/api/v1/runs/{run['id']}").status_code == 404
    assert c.get("/api/v1/runs").json()["runs"] == []
    assert not (tmp_path / "data" / "runs" / run["id"]).exists()  # its files are gone too
    assert c.delete(f"/api/v1/runs/{run['id']}").status_code == 404


def test_runs_an_older_version_only_marked_deleted_are_removed_at_start(
        make_client, tmp_path: Path) -> None:
    c = make_client(max_concurrent_runs=1)
    run_id = c.post("/api/v1/runs", json=tiny_run(seed=6, total_frames=10_000)).json()["id"]
    c.post(f"/api/v1/runs/{run_id}/stop")
    c.__exit__(None, None, None)
    with sqlite3.connect(tmp_path / "data" / "daemon.db") as db:  # the old DELETE's tombstone
        db.execute("UPDATE daemon_runs SET deleted=1 WHERE id=?", (run_id,))
    assert (tmp_path / "data" / "runs" / run_id).is_dir()
    c = make_client()
    assert c.get(f"/api/v1/runs/{run_id}").status_code == 404
    assert not (tmp_path / "data" / "runs" / run_id).exists()
    with sqlite3.connect(tmp_path / "data" / "simguard.db") as db:
        assert db.execute("SELECT COUNT(*) FROM runs WHERE id=?", (run_id,)).fetchone() == (0,)

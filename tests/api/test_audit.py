"""POST /api/v1/runs/{id}/audit and GET /api/v1/runs/{id}/audits/{job}: a real daemon under
uvicorn on loopback trains a ThinWall-v0 run with the guard off, the audit job finds what the
Python audit finds, a rollback job moves the run back; 404, 409 and 422 name field and value."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import httpx
import pytest
from api_support import free_port, start_daemon, wait_for

from service import Run
from service.audit.check import audit
from service.audit.options import AuditOptions

RUN = dict(env_id="simguard/ThinWall-v0", guard=False, seed=5, hidden_sizes=[16],
           batch_size=16, replay_capacity=2000, block_size=250, learning_starts=200,
           train_every=4, epsilon_decay_frames=1000)


def _job(base: str, run_id: str, job_id: int) -> dict[str, Any]:
    r = httpx.get(f"{base}/runs/{run_id}/audits/{job_id}", timeout=10)
    assert r.status_code == 200, r.text
    body: dict[str, Any] = r.json()
    assert body["frames_done"] <= body["frames_total"] or body["frames_total"] == 0
    return body


def _finished(base: str, run_id: str, job_id: int) -> dict[str, Any]:
    return wait_for(lambda: (b := _job(base, run_id, job_id))["state"] != "running" and b,
                    timeout=120)


@pytest.mark.slow
def test_audit_job_over_http(tmp_path: Path) -> None:
    data, port = tmp_path / "data", free_port()
    base = f"http://127.0.0.1:{port}/api/v1"
    proc = start_daemon(data, port)
    try:
        r = httpx.post(f"{base}/runs", json={**RUN, "total_frames": 1500}, timeout=60)
        assert r.status_code == 201, r.text
        run_id = r.json()["id"]
        # 409: its worker holds it
        assert wait_for(lambda: httpx.get(f"{base}/runs/{run_id}").json()["state"]
                        in ("running", "finished"))
        busy = httpx.post(f"{base}/runs/{run_id}/audit", json={}, timeout=10)
        if busy.status_code != 202:  # still training
            assert busy.status_code == 409 and busy.json()["field"] == "state"
        wait_for(lambda: httpx.get(f"{base}/runs/{run_id}").json()["state"] == "finished",
                 timeout=120)

        # 422 and 404, each naming the field and the value
        bad = httpx.post(f"{base}/runs/{run_id}/audit", json={"detectors": ["nope"]})
        assert bad.status_code == 422
        assert (bad.json()["field"], bad.json()["value"]) == ("detectors", "nope")
        neg = httpx.post(f"{base}/runs/{run_id}/audit", json={"from_frame": -1})
        assert neg.status_code == 422 and neg.json()["field"] == "from_frame"
        act = httpx.post(f"{base}/runs/{run_id}/audit", json={"action": "erase"})
        assert act.status_code == 422 and act.json()["field"] == "action"
        missing = httpx.post(f"{base}/runs/nosuch/audit", json={})
        assert missing.status_code == 404 and missing.json()["value"] == "nosuch"
        nojob = httpx.get(f"{base}/runs/{run_id}/audits/99")
        assert nojob.status_code == 404
        assert (nojob.json()["field"], nojob.json()["value"]) == ("job", 99)

        started = httpx.post(f"{base}/runs/{run_id}/audit", json={}, timeout=10)
        assert started.status_code == 202, started.text
        job = started.json()
        assert job["state"] == "running" and job["run_id"] == run_id
        second = httpx.post(f"{base}/runs/{run_id}/audit", json={}, timeout=10)
        if second.status_code == 409:  # the first still holds the run
            assert "busy" in second.json()["message"]
        else:
            _finished(base, run_id, second.json()["id"])
        done = _finished(base, run_id, job["id"])
        assert done["state"] == "done", done
        result = done["result"]
        assert done["frames_done"] == done["frames_total"] == result["frames_stored"] == 1500
        assert done["divergence"] is None and done["violations_found"] >= 1

        # the same as the audit in Python over the same store (the daemon is idle)
        with Run.open(data, run_id) as run:
            mine = audit(run.storage, run.config, AuditOptions()).to_dict()
        for key in ("frames_resimulated", "frames_skipped", "dead_ends", "episodes",
                    "checkpoints_verified", "new_violations", "first_new_frame"):
            assert result[key] == mine[key], key
        assert result["by_detector"] == {k: list(v) for k, v in mine["by_detector"].items()}

        rolled = httpx.post(f"{base}/runs/{run_id}/audit", json={"action": "rollback"})
        assert rolled.status_code == 202
        back = _finished(base, run_id, rolled.json()["id"])
        assert back["state"] == "done", back
        restore = back["result"]["result"]
        assert restore["checkpoint_frame"] <= mine["first_new_frame"]
        assert httpx.get(f"{base}/runs/{run_id}").json()["frame"] == restore["frame_after"]
    finally:
        proc.terminate()
        proc.wait(30)


def test_audit_job_in_process_fast(make_client: Any) -> None:
    """The fast variant: the app in process (TestClient), a short run, one audit job, and the
    bodies refused with their field."""
    client = make_client()
    r = client.post("/api/v1/runs", json={**RUN, "total_frames": 300})
    assert r.status_code == 201, r.text
    run_id = r.json()["id"]
    wait_for(lambda: client.get(f"/api/v1/runs/{run_id}").json()["state"] == "finished")
    for body, field in (({"detectors": []}, "detectors"),
                        ({"profile": {"bogus": 1}}, "profile.bogus"), ({"extra": 1}, "extra"),
                        ({"from_frame": False}, "from_frame"), ({"from_frame": "3"}, "from_frame")):
        bad = client.post(f"/api/v1/runs/{run_id}/audit", json=body)
        assert bad.status_code == 422, bad.text
        assert bad.json()["field"] == field
    started = client.post(f"/api/v1/runs/{run_id}/audit", json={"detectors": ["tunnelling"]})
    assert started.status_code == 202, started.text
    job_id = started.json()["id"]
    done = wait_for(lambda: (b := client.get(f"/api/v1/runs/{run_id}/audits/{job_id}")
                             .json())["state"] != "running" and b, timeout=120)
    assert done["state"] == "done", done
    assert done["result"]["detectors"] == ["tunnelling"]
    assert done["result"]["frames_resimulated"] == done["frames_total"] == 300
    assert client.get(f"/api/v1/runs/{run_id}/audits/{job_id + 1}").status_code == 404

"""The daemon with real worker processes training real runs: scheduling, controls, restores,
and crashes (SIGKILL of a worker, an exception in one) that fail only their own run."""

from __future__ import annotations

import os
import signal
import sqlite3
from pathlib import Path

from api_support import tiny_run, wait_for

RUNS = "/api/v1/runs"


def _get(c, run_id: str) -> dict:
    r = c.get(f"{RUNS}/{run_id}")
    assert r.status_code == 200, r.text
    return r.json()


def test_live_run_trains_pauses_resumes_restores_and_queues(make_client) -> None:
    c = make_client(max_concurrent_runs=1)
    a = c.post(f"{RUNS}", json=tiny_run(seed=1)).json()["id"]
    b = c.post(f"{RUNS}", json=tiny_run(seed=2, total_frames=300)).json()["id"]
    run = wait_for(lambda: (r := _get(c, a))["frame"] >= 500 and r, timeout=90)
    assert run["state"] == "running" and run["fps"] > 0 and run["episodes"] > 0
    assert run["replay_window"]["newest_frame"] >= run["replay_window"]["oldest_frame"]
    assert _get(c, b)["state"] == "pending"  # one slot: the second run waits

    points = c.get(f"{RUNS}/{a}/metrics").json()["points"]
    frames = [p["frame"] for p in points]
    assert frames == sorted(frames) and frames[-1] > 0
    assert any(p["loss"] is not None for p in points)
    newer = c.get(f"{RUNS}/{a}/metrics", params={"since": frames[-1]}).json()["points"]
    assert all(p["frame"] > frames[-1] for p in newer)

    assert c.post(f"{RUNS}/{a}/pause").json()["state"] == "paused"
    held = wait_for(lambda: (r := _get(c, a))["fps"] == 0 and r)["frame"]
    wait_for(lambda: _get(c, a)["frame"] == held, timeout=2)
    assert c.post(f"{RUNS}/{a}/pause").status_code == 409
    assert c.post(f"{RUNS}/{a}/resume").json()["state"] == "running"
    wait_for(lambda: _get(c, a)["frame"] > held + 100)

    before = _get(c, a)["frame"]
    rep = c.post(f"{RUNS}/{a}/restore", json={"frame": 250})
    assert rep.status_code == 200, rep.text
    report = rep.json()
    assert report["checkpoint_frame"] == 200 and report["frame_after"] == 200
    assert report["frame_before"] >= before and report["reason"] == "manual"
    restores = c.get(f"{RUNS}/{a}/restores").json()["restores"]
    assert [r["id"] for r in restores if r["reason"] == "manual"] == [report["id"]]
    future = c.post(f"{RUNS}/{a}/restore", json={"frame": 10**12})
    assert future.status_code == 409 and future.json()["field"] == "frame"

    stopped = c.post(f"{RUNS}/{a}/stop").json()
    assert stopped["state"] == "stopped"
    cps = c.get(f"{RUNS}/{a}/checkpoints").json()["checkpoints"]
    assert [x["frame"] for x in cps] == sorted(x["frame"] for x in cps)
    assert cps[-1]["frame"] == stopped["frame"]  # stop checkpointed the state it stopped at
    # the slot is free: the queued run trains to its frame budget and finishes
    done = wait_for(lambda: (r := _get(c, b))["state"] == "finished" and r, timeout=90)
    assert done["frame"] == 300 and done["checkpoints"]["newest_frame"] == 300


def test_a_crashing_run_fails_alone(make_client) -> None:
    c = make_client(max_concurrent_runs=2)
    victim = c.post(f"{RUNS}", json=tiny_run(seed=3)).json()["id"]
    other = c.post(f"{RUNS}", json=tiny_run(seed=4)).json()["id"]
    pid = wait_for(lambda: (r := _get(c, victim))["frame"] > 100 and r.get("resumed_from")
                   is not None and c.app.state.daemon.live(victim)["pid"], timeout=90)
    wait_for(lambda: _get(c, other)["frame"] > 100, timeout=90)
    os.kill(pid, signal.SIGKILL)
    failed = wait_for(lambda: (r := _get(c, victim))["state"] == "failed" and r)
    assert "SIGKILL" in failed["error"]
    at = _get(c, other)["frame"]
    wait_for(lambda: _get(c, other)["frame"] > at + 100)  # the other run goes on
    assert c.get("/readyz").status_code == 200

    # an exception in a worker: a damaged newest checkpoint stops the resume, named
    cps = c.get(f"{RUNS}/{victim}/checkpoints").json()["checkpoints"]
    assert cps, "the killed run kept its durable checkpoints"
    data_dir = Path(c.app.state.settings.data_dir)
    with sqlite3.connect(f"file:{data_dir / 'simguard.db'}?mode=ro", uri=True) as db:
        rel = db.execute("SELECT path FROM checkpoints WHERE run_id=? ORDER BY frame DESC",
                         (victim,)).fetchone()[0]
    newest = data_dir / "runs" / victim / rel  # the committed one, not an orphan
    newest.write_bytes(newest.read_bytes()[:20])
    assert c.post(f"{RUNS}/{victim}/resume").status_code == 200
    again = wait_for(lambda: (r := _get(c, victim))["state"] == "failed" and r["error"] !=
                     failed["error"] and r, timeout=90)
    assert newest.name in again["error"]
    assert _get(c, other)["state"] == "running"

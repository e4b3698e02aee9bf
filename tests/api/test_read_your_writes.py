"""Read-your-writes: once a command (pause, resume, restore, stop) has answered, every read of
its run shows the command's effect. The worker's reply carries its status after the command
and the daemon records it before it answers, so no read can see the status from before."""

from __future__ import annotations

import signal
from pathlib import Path

import httpx
import pytest
from api_support import free_port, start_daemon, tiny_run, wait_for


def _rounds(tmp_path: Path, rounds: int) -> None:
    port = free_port()
    proc = start_daemon(tmp_path / "data", port, env={"SIMGUARD_STATUS_INTERVAL_S": "0.1"})
    try:
        c = httpx.Client(base_url=f"http://127.0.0.1:{port}/api/v1", timeout=30)
        run_id = c.post("/runs", json=tiny_run()).json()["id"]
        run = f"/runs/{run_id}"
        wait_for(lambda: c.get(run).json()["frame"] > 150, timeout=90)
        restores = c.get(run).json()["restores"]
        for i in range(rounds):
            paused = c.post(f"{run}/pause").json()
            seen = c.get(run).json()
            assert (seen["state"], seen["frame"]) == ("paused", paused["frame"]), i
            # the pause reply's frame is where the run then sits
            assert c.get(run).json()["frame"] == paused["frame"], i

            rep = c.post(f"{run}/restore", json={"frame": paused["frame"] - 1})
            assert rep.status_code == 200, rep.text
            report = rep.json()
            after = report["frame_after"]
            assert report["frame_before"] == paused["frame"] > after, report
            seen = c.get(run).json()
            assert seen["frame"] == after, (i, report, seen)
            assert seen["restores"] == restores + 1, i
            restores += 1
            assert c.get(f"{run}/restores").json()["restores"][-1]["id"] == report["id"]
            if i % 10 == 0:  # the curve past the restored frame is gone too
                curve = c.get(f"{run}/metrics", params={"since": after}).json()
                assert curve["points"] == [], (i, curve)

            assert c.post(f"{run}/resume").json()["state"] == "running"
            assert c.get(run).json()["state"] == "running", i
            # trained past the restored frame, so that the next restore moves it back again
            wait_for(lambda: c.get(run).json()["frame"] > after, every=0.02)  # noqa: B023

        stopped = c.post(f"{run}/stop").json()
        seen = c.get(run).json()
        assert seen["state"] == "stopped" and seen["frame"] == stopped["frame"]
        assert seen["checkpoints"]["newest_frame"] == stopped["frame"]
        # a run without a worker restores in the daemon: its reads show that too
        report = c.post(f"{run}/restore", json={"frame": stopped["frame"] - 1}).json()
        assert c.get(run).json()["frame"] == report["frame_after"] < stopped["frame"]
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(60)


def test_every_read_after_a_command_shows_its_effect(tmp_path: Path) -> None:
    _rounds(tmp_path, 20)


@pytest.mark.slow
def test_a_hundred_rounds_of_pause_restore_resume(tmp_path: Path) -> None:
    _rounds(tmp_path, 100)

"""The daemon as a process under uvicorn: SIGKILL during training then restart (every run
listed, checkpoints verify against their digests, resume from the newest), and SIGTERM (runs
checkpoint and stop cleanly, and resume at the next start)."""

from __future__ import annotations

import json
import shutil
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import httpx
from api_support import (
    free_port,
    proc_stat,
    process_gone,
    start_daemon,
    tiny_run,
    wait_for,
)

from service import Run


def _checkpoints(data_dir: Path, run_id: str) -> list[tuple[int, str]]:
    with sqlite3.connect(f"file:{data_dir / 'simguard.db'}?mode=ro", uri=True) as db:
        return db.execute("SELECT frame, digest FROM checkpoints WHERE run_id=? ORDER BY frame",
                          (run_id,)).fetchall()


def test_sigkill_of_the_daemon_then_restart(tmp_path: Path) -> None:
    data, port = tmp_path / "data", free_port()
    api = f"http://127.0.0.1:{port}/api/v1"
    proc = start_daemon(data, port)
    try:
        ids = [httpx.post(f"{api}/runs", json=tiny_run(seed=s), timeout=30).json()["id"]
               for s in (7, 8)]
        httpx.post(f"{api}/runs/{ids[1]}/stop", timeout=60)  # one run not training
        wait_for(lambda: len(_checkpoints(data, ids[0])) >= 4, timeout=90)
        worker = httpx.get(f"{api}/runs/{ids[0]}", timeout=5).json()
        assert worker["state"] == "running"
        workers = _children(proc.pid)
        assert workers, f"no child process of the daemon (pid {proc.pid}) found"
    finally:
        proc.kill()  # SIGKILL: no shutdown, no checkpoint
        proc.wait(10)
    # The worker dies with the daemon (PDEATHSIG), but not at once: it may still commit a
    # checkpoint, which the restart must then resume from. Read the store once it is gone.
    wait_for(lambda: all(process_gone(pid) for pid in workers), timeout=10)

    cps = _checkpoints(data, ids[0])
    for frame, digest in (cps[0], cps[len(cps) // 2], cps[-1]):
        copy = tmp_path / f"copy{frame}"
        shutil.copytree(data, copy)
        with Run.open(copy, ids[0], at_frame=frame) as run:  # raises if the digest differs
            assert run.frame == frame and run.digest() == digest

    proc = start_daemon(data, port)
    try:
        runs = {r["id"]: r for r in httpx.get(f"{api}/runs", timeout=10).json()["runs"]}
        assert set(runs) == set(ids)
        assert runs[ids[1]]["state"] == "stopped"
        resumed = wait_for(lambda: (r := httpx.get(f"{api}/runs/{ids[0]}", timeout=5).json())
                           ["resumed_from"] is not None and r["state"] == "running" and r,
                           timeout=90)
        assert resumed["resumed_from"] == cps[-1][0]  # the newest durable checkpoint
        wait_for(lambda: httpx.get(f"{api}/runs/{ids[0]}", timeout=5).json()["frame"]
                 > cps[-1][0] + 100, timeout=60)
    finally:
        _stop_cleanly(proc)
    # SIGTERM: the run checkpointed where it stopped and is still marked to resume
    newest = _checkpoints(data, ids[0])[-1][0]
    with sqlite3.connect(data / "daemon.db") as db:
        state, status = db.execute("SELECT state, status FROM daemon_runs WHERE id=?",
                                   (ids[0],)).fetchone()
    assert state == "running"
    assert newest == json.loads(status)["frame"] > cps[-1][0] + 100


def _stop_cleanly(proc: subprocess.Popen[bytes]) -> None:
    """SIGTERM: exit 0, and no worker reported as stuck (each stops at its next step)."""
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0
    assert b"did not stop" not in out, out.decode()[-2000:]


def _children(pid: int) -> list[int]:
    """Processes whose parent is pid (a spawned worker's command line does not name its run)."""
    pids = [int(entry.name) for entry in Path("/proc").iterdir() if entry.name.isdigit()]
    return [p for p in pids if (fields := proc_stat(p)) is not None and int(fields[1]) == pid]


def test_resume_on_start_can_be_turned_off(tmp_path: Path) -> None:
    data, port = tmp_path / "data", free_port()
    api = f"http://127.0.0.1:{port}/api/v1"
    proc = start_daemon(data, port)
    run_id = httpx.post(f"{api}/runs", json=tiny_run(), timeout=30).json()["id"]
    wait_for(lambda: httpx.get(f"{api}/runs/{run_id}", timeout=5).json()["frame"] > 0,
             timeout=60)
    _stop_cleanly(proc)
    proc = start_daemon(data, port, env={"SIMGUARD_RESUME_ON_START": "false"})
    try:
        assert httpx.get(f"{api}/runs/{run_id}", timeout=5).json()["state"] == "stopped"
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(60)


def test_sigterm_stops_the_default_run_cleanly(tmp_path: Path) -> None:
    data, port = tmp_path / "data", free_port()
    api = f"http://127.0.0.1:{port}/api/v1"
    proc = start_daemon(data, port, argv=[
        sys.executable, "-m", "service.serve_cli", "serve", "--host", "127.0.0.1", "--port",
        str(port), "--data-dir", str(data)])
    try:
        run = wait_for(lambda: (r := httpx.get(f"{api}/runs", timeout=5).json()["runs"])
                       and r[0]["frame"] > 2_000 and r[0], timeout=90)
    finally:
        _stop_cleanly(proc)
    with sqlite3.connect(f"file:{data / 'simguard.db'}?mode=ro", uri=True) as db:
        reason = db.execute("SELECT reason FROM checkpoints WHERE run_id=? ORDER BY frame DESC",
                            (run["id"],)).fetchone()[0]
    assert reason == "close"  # the worker checkpointed where it stopped, it was not killed

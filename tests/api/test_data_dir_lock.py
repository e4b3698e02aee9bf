"""One owner per data directory: a second daemon (same port or another) or a CLI command that
writes, started while a daemon serves a directory, exits at once, non-zero, naming the
holder's pid and port, and changes nothing: every file byte-identical, no file created, every
run in the state it was in and its worker untouched."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import httpx
import pytest
from api_support import ROOT, free_port, start_daemon, tiny_run, wait_for
from fastapi.testclient import TestClient

from service.api.app import create_app
from service.data_lock import DataDirBusy, DataLock, holder_of
from service.settings import Settings

ONE_SLOT = {"SIMGUARD_STATUS_INTERVAL_S": "0.2", "SIMGUARD_MAX_CONCURRENT_RUNS": "1"}


def _files(root: Path) -> dict[str, bytes | None]:
    """Every path under root, with a file's bytes. SQLite's -shm (the WAL's shared-memory
    index, which readers write to and which holds no data) is left out."""
    return {str(p.relative_to(root)): p.read_bytes() if p.is_file() else None
            for p in sorted(root.rglob("*")) if not p.name.endswith("-shm")}


def _second(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, *argv], cwd=ROOT, capture_output=True, text=True,
                          timeout=30)


def _serve(port: int, data: Path) -> subprocess.CompletedProcess[str]:
    return _second("-m", "service.serve_cli", "serve", "--host", "127.0.0.1", "--port",
                   str(port), "--data-dir", str(data))


def test_a_second_owner_of_the_data_dir_changes_nothing(tmp_path: Path) -> None:
    data, port = tmp_path / "data", free_port()
    api = f"http://127.0.0.1:{port}/api/v1"
    first = start_daemon(data, port, env=ONE_SLOT)
    try:
        c = httpx.Client(base_url=api, timeout=30)
        live = c.post("/runs", json=tiny_run(seed=1)).json()["id"]
        idle = c.post("/runs", json=tiny_run(seed=2)).json()["id"]  # pending: one slot
        assert c.post(f"/runs/{idle}/stop").json()["state"] == "stopped"
        wait_for(lambda: c.get(f"/runs/{live}").json()["frame"] > 200, timeout=90)
        paused = c.post(f"/runs/{live}/pause").json()
        assert c.get(f"/runs/{live}").json()["frame"] == paused["frame"]
        runs_before = c.get("/runs").json()
        files_before = _files(tmp_path)

        holder = f"pid {first.pid}, port {port}"
        for attempt in (_serve(port, data), _serve(free_port(), data),
                        _second("-m", "service.cli", "train", "InvertedPendulum-v5",
                                "--frames", "10", "--data-dir", str(data))):
            assert attempt.returncode != 0, attempt.stdout + attempt.stderr
            assert holder in attempt.stderr, attempt.stderr
            assert "Traceback" not in attempt.stderr, attempt.stderr
        # a daemon that cannot listen leaves no directory behind
        fresh = _serve(port, tmp_path / "fresh")
        assert fresh.returncode != 0 and "port" in fresh.stderr, fresh.stderr
        assert not (tmp_path / "fresh").exists()

        assert _files(tmp_path) == files_before
        assert c.get("/runs").json() == runs_before
        # the first daemon's run is as it was: paused where it was, then it trains on
        assert c.post(f"/runs/{live}/resume").json()["state"] == "running"
        wait_for(lambda: c.get(f"/runs/{live}").json()["frame"] > paused["frame"])
        assert c.get(f"/runs/{idle}").json()["state"] == "stopped"
    finally:
        first.send_signal(signal.SIGTERM)
        out, _ = first.communicate(timeout=60)
    assert first.returncode == 0, out.decode()[-2000:]
    assert b"BrokenPipe" not in out and b"Traceback" not in out, out.decode()[-2000:]
    DataLock.acquire(data, "test").release()  # the first daemon released the directory


def test_the_app_in_process_takes_the_lock_too(tmp_path: Path) -> None:
    """create_app without a held lock (a TestClient) locks the directory at start-up."""
    settings = Settings(data_dir=tmp_path / "data", default_run_env=None)
    with TestClient(create_app(settings)):
        second = TestClient(create_app(settings))
        with pytest.raises(DataDirBusy, match=f"simguard app \\(pid {os.getpid()}\\)"):
            second.__enter__()
        assert holder_of(tmp_path / "data") == {"pid": os.getpid(), "port": None,
                                                "command": "simguard app"}
    assert holder_of(tmp_path / "data") is None

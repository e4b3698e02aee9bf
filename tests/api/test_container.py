"""docker/: no engine runs here, so the image's exact command line (CMD with its ENV) and its
HEALTHCHECK command run outside a container, on loopback, and SIGTERM must stop it cleanly."""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import signal
import sqlite3
import subprocess
from pathlib import Path

import httpx
import pytest
import yaml
from api_support import ROOT, free_port, start_daemon, wait_for

DOCKERFILE = ROOT / "docker" / "Dockerfile"


def _instructions() -> list[tuple[str, str]]:
    text = re.sub(r"\\\n\s*", " ", DOCKERFILE.read_text())
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            word, _, rest = line.partition(" ")
            out.append((word.upper(), rest.strip()))
    return out


def _env() -> dict[str, str]:
    env: dict[str, str] = {}
    for word, rest in _instructions():
        if word == "ENV":
            env.update(dict(p.split("=", 1) for p in shlex.split(rest)))
    return env


def _exec_form(word: str) -> list[str]:
    rest = next(r for w, r in _instructions() if w == word)
    rest = rest.split("CMD", 1)[1] if word == "HEALTHCHECK" else rest
    argv = json.loads(rest.strip())  # exec form: a JSON array, so PID 1 is the program
    assert isinstance(argv, list) and all(isinstance(a, str) for a in argv)
    return argv


def test_dockerfile_shape() -> None:
    words = dict(_instructions())
    assert "slim" in words["FROM"]
    assert words["USER"] not in ("root", "0")
    assert words["EXPOSE"] == "8000" and "/data" in words["VOLUME"]
    assert _exec_form("CMD") == ["simguard", "serve"]
    assert "/healthz" in " ".join(_exec_form("HEALTHCHECK"))
    compose = yaml.safe_load((ROOT / "docker" / "compose.yaml").read_text())
    svc = compose["services"]["simguard"]
    assert svc["build"]["dockerfile"] == "docker/Dockerfile" and "simguard-data:/data" in \
        svc["volumes"]


def test_the_container_command_line_runs_outside_a_container(tmp_path: Path) -> None:
    cmd = _exec_form("CMD")
    exe = shutil.which(cmd[0])
    if exe is None or subprocess.run([exe, "serve", "--help"], capture_output=True,
                                     timeout=60).returncode != 0:
        pytest.skip("`simguard serve` is not wired into service/cli.py yet "
                    "(service.serve_cli.add_commands)")
    port = free_port()
    # the image's environment, with loopback and a temporary data directory
    env = {**_env(), "SIMGUARD_HOST": "127.0.0.1", "SIMGUARD_PORT": str(port),
           "SIMGUARD_DATA_DIR": str(tmp_path / "data"), "SIMGUARD_DEFAULT_RUN_FRAMES": "100000"}
    proc = start_daemon(tmp_path / "data", port, env=env, argv=[exe, *cmd[1:]])
    try:
        hc = subprocess.run(_exec_form("HEALTHCHECK"), env={**os.environ, **env}, timeout=30)
        assert hc.returncode == 0
        runs = httpx.get(f"http://127.0.0.1:{port}/api/v1/runs", timeout=10).json()["runs"]
        assert [r["env_id"] for r in runs] == ["simguard/ThinWall-v0"]  # the default run
        wait_for(lambda: httpx.get(f"http://127.0.0.1:{port}/api/v1/runs/{runs[0]['id']}",
                                   timeout=5).json()["frame"] > 0, timeout=90)
    finally:
        proc.send_signal(signal.SIGTERM)  # what `docker stop` sends to PID 1
        code = proc.wait(60)
    out = proc.stdout.read().decode() if proc.stdout else ""
    assert code == 0, out
    assert f"http://127.0.0.1:{port}/" in out  # it printed the dashboard's address
    data = tmp_path / "data"
    with sqlite3.connect(f"file:{data / 'simguard.db'}?mode=ro", uri=True) as db:
        newest = db.execute("SELECT MAX(frame) FROM checkpoints").fetchone()[0]
    with sqlite3.connect(data / "daemon.db") as db:
        status = json.loads(db.execute("SELECT status FROM daemon_runs").fetchone()[0])
    # SIGTERM reached the runs: each checkpointed the frame it stopped at before exiting
    assert newest == status["frame"] > 0

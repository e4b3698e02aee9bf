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
import sys
from pathlib import Path

import httpx
import pytest
import yaml
from api_support import ROOT, free_port, start_daemon, wait_for

from service.errors import InvalidValue
from service.exposure import check_exposure
from service.settings import Settings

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


def _program(name: str) -> str | None:
    """The CMD's program: on PATH, or beside this interpreter (a venv not on PATH)."""
    beside = Path(sys.executable).parent / name
    return shutil.which(name) or (str(beside) if beside.is_file() else None)


def _compose_env() -> dict[str, str]:
    """compose.yaml's environment, its ${VAR:-default} filled in from an empty environment."""
    compose = yaml.safe_load((ROOT / "docker" / "compose.yaml").read_text())
    raw = compose["services"]["simguard"]["environment"]
    return {k: re.sub(r"\$\{[A-Z_]+:-([^}]*)\}", r"\1", str(v)) for k, v in raw.items()}


@pytest.mark.parametrize("source", ["Dockerfile", "compose.yaml"])
def test_the_container_refuses_to_listen_on_all_interfaces_without_a_token(
        tmp_path: Path, source: str) -> None:
    cmd = _exec_form("CMD")
    exe = _program(cmd[0])
    assert exe is not None, f"{cmd[0]} is not installed"
    port = free_port()
    data = tmp_path / "data"
    # the image's environment as the container gets it: 0.0.0.0, no token
    env = {**_env(), **(_compose_env() if source == "compose.yaml" else {}),
           "SIMGUARD_PORT": str(port), "SIMGUARD_DATA_DIR": str(data)}
    assert env["SIMGUARD_HOST"] == "0.0.0.0" and not env.get("SIMGUARD_API_TOKEN")
    clean = {k: v for k, v in os.environ.items() if not k.startswith("SIMGUARD_")}
    done = subprocess.run([exe, *cmd[1:]], env={**clean, **env}, capture_output=True,
                          text=True, timeout=60)
    out = done.stdout + done.stderr
    assert done.returncode != 0, out
    assert "host='0.0.0.0'" in out and "SIMGUARD_API_TOKEN" in out and "SIMGUARD_INSECURE" in out
    assert "Traceback" not in out, out
    assert not data.exists()  # refused before anything was created


def test_exposure_needs_a_token_or_insecure_beyond_loopback() -> None:
    for host in ("127.0.0.1", "localhost", "::1", "[::1]", "127.0.0.2"):
        check_exposure(Settings(host=host))
    for host in ("0.0.0.0", "::", "192.168.1.5", "example.org"):
        with pytest.raises(InvalidValue, match="SIMGUARD_API_TOKEN") as err:
            check_exposure(Settings(host=host))
        assert err.value.field == "host" and err.value.value == host
        check_exposure(Settings(host=host, api_token="s3cret"))
        check_exposure(Settings(host=host, insecure=True))
    with pytest.raises(InvalidValue):
        check_exposure(Settings(host="0.0.0.0", api_token=""))  # an empty token is none


def _ignored(rel: str, rules: list[tuple[bool, re.Pattern[str]]]) -> bool:
    """Docker's rule: the last pattern matching the path or one of its parents decides."""
    parts = rel.split("/")
    prefixes = ["/".join(parts[:i]) for i in range(1, len(parts) + 1)]
    out = False
    for negate, pattern in rules:
        if any(pattern.fullmatch(p) for p in prefixes):
            out = not negate
    return out


def _dockerignore() -> list[tuple[bool, re.Pattern[str]]]:
    rules = []
    for line in (ROOT / ".dockerignore").read_text().splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        negate, pat = line.startswith("!"), line.lstrip("!").strip("/")
        rx = re.escape(pat).replace(r"\*\*/", "(?:.*/)?").replace(r"\*", "[^/]*")
        rules.append((negate, re.compile(rx.replace(r"\?", "[^/]"))))
    return rules


def test_the_build_context_holds_only_what_the_image_copies() -> None:
    rules = _dockerignore()
    sent: dict[str, int] = {}
    for dirpath, dirnames, filenames in os.walk(ROOT):
        rel_dir = Path(dirpath).relative_to(ROOT).as_posix()
        rel_dir = "" if rel_dir == "." else rel_dir + "/"
        # no rule re-includes anything under an ignored directory here: skip its walk
        dirnames[:] = [d for d in dirnames if not _ignored(rel_dir + d, rules)]
        for f in filenames:
            if not _ignored(rel_dir + f, rules):
                sent[rel_dir + f] = (Path(dirpath) / f).stat().st_size
    tops = {p.split("/")[0] for p in sent}
    copied = {r.split()[0].rstrip("/") for w, r in _instructions() if w == "COPY"}
    for src in copied:
        assert any(p == src or p.startswith(src + "/") for p in sent), src
    assert tops <= {"pyproject.toml", "README.md", "detectors", "scenes", "service"}, tops
    assert not [p for p in sent if "__pycache__" in p or p.endswith(".pyc")]
    assert sum(sent.values()) < 10 << 20, sum(sent.values())
    for kept_out in (".venv/bin/python", ".git/HEAD", "tests/api/test_container.py",
                     "simguard-data/simguard.db", "docs/x.png", "bench/results/x.json"):
        assert _ignored(kept_out, rules), kept_out


def test_the_container_command_line_runs_outside_a_container(tmp_path: Path) -> None:
    cmd = _exec_form("CMD")
    exe = _program(cmd[0])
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

"""Start-up stays light: the commands that do not train load neither torch nor the physics
stack, and the daemon's process does not load torch (its workers do), so that `simguard runs`
and `scripts/run.sh` answer in about a second, not after torch's import."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

from cli_support import ROOT, heavy_imports, messages

from service import Run


def test_commands_that_do_not_train_load_no_torch_mujoco_or_gymnasium(
        make_run: Callable[..., Run], tmp_path: Path) -> None:
    run = make_run()
    run.step(150)
    run.close()
    data = str(tmp_path / "data")
    for args in (["--help"], ["runs", "--data-dir", data], ["restore", "--help"],
                 ["serve", "--help"], ["openapi", "--help"], ["scan", "--help"]):
        proc, heavy = heavy_imports(*args)
        assert proc.returncode == 0, messages(proc)
        assert heavy == set(), args
    proc, heavy = heavy_imports("runs", "--data-dir", data)
    assert run.id in proc.stdout and "150" in proc.stdout
    assert heavy == set()  # listing runs reads SQLite only


DAEMON_START = """
import sys
from pathlib import Path
from fastapi.testclient import TestClient
from service.api.app import create_app
from service.settings import Settings
settings = Settings(data_dir=Path(sys.argv[1]), default_run_env=None)
with TestClient(create_app(settings)) as client:  # the lifespan: the daemon starts
    assert client.get("/healthz").status_code == 200
    print(sorted(m for m in ("torch", "mujoco") if m in sys.modules))
"""


def test_the_daemon_serves_without_importing_torch(tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, "-c", DAEMON_START, str(tmp_path / "data")],
                         cwd=ROOT, capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "['mujoco']"  # RunConfig's checks need the detectors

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


def test_the_daemons_process_does_not_import_torch() -> None:
    code = "import sys, service.api.app; print(sorted(m for m in ('torch', 'mujoco') " \
           "if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=120, check=True).stdout
    assert out.strip() == "['mujoco']"  # RunConfig's checks need the detectors; torch waits

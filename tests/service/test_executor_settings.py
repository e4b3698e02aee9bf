"""Choosing the executor: local by default and without importing ray; `--executor ray` refused
before anything is bound or created when the address is missing, malformed or silent, or when
ray is not installed, naming the field and the value."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

import pytest
from pydantic import ValidationError

from service.settings import Settings

ROOT = Path(__file__).resolve().parents[2]


def _serve(tmp_path: Path, *args: str, prelude: str = "") -> subprocess.CompletedProcess[str]:
    code = (f"import sys; {prelude}from service.serve_cli import main; "
            f"sys.exit(main(sys.argv[1:]))")
    return subprocess.run(
        [sys.executable, "-c", code, "serve", "--port", "0", "--data-dir",
         str(tmp_path / "data"), "--no-default-run", *args],
        cwd=ROOT, capture_output=True, text=True, timeout=60)


def _silent_port() -> int:
    with socket.socket() as s:  # bound, then closed: nothing listens there
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_the_default_is_local_and_imports_no_ray(tmp_path: Path) -> None:
    code = ("import sys; from service.settings import Settings; "
            "from service.executor.factory import open_executor; "
            "import service.api.app, service.serve_cli, service.daemon.core; "
            f"e = open_executor(Settings(data_dir={str(tmp_path)!r})); "
            "assert e.name == 'local', e.name; assert 'ray' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True, timeout=60)


def test_ray_needs_an_address() -> None:
    with pytest.raises(ValidationError, match="ray_address=None: executor='ray' needs"):
        Settings(executor="ray")
    assert Settings(executor="RAY", ray_address="auto").executor == "ray"
    with pytest.raises(ValidationError, match="executor"):
        Settings(executor="kubernetes")


@pytest.mark.parametrize(("address", "says"), [
    ("127.0.0.1:{port}", "no Ray cluster answers there"),
    ("ray://127.0.0.1:10001", "not HOST:PORT"),
    ("nocolon", "not HOST:PORT"),
])
def test_a_bad_address_is_refused_before_binding(tmp_path: Path, address: str,
                                                 says: str) -> None:
    address = address.format(port=_silent_port())
    # ray stays unimportable: the address is judged before ray is imported
    done = _serve(tmp_path, "--executor", "ray", "--ray-address", address,
                  prelude="sys.modules['ray'] = None; ")
    assert done.returncode == 2, done.stderr
    assert f"ray_address={address!r}: {says}" in done.stderr
    assert not (tmp_path / "data").exists()


def test_ray_not_installed_is_named(tmp_path: Path) -> None:
    with socket.socket() as listener:  # something answers, so the import is what fails
        listener.bind(("127.0.0.1", 0))
        listener.listen()
        port = listener.getsockname()[1]
        done = _serve(tmp_path, "--executor", "ray", "--ray-address", f"127.0.0.1:{port}",
                      prelude="sys.modules['ray'] = None; ")
    assert done.returncode == 2, done.stderr
    assert "executor='ray': ray is not installed: pip install 'simguard[cluster]'" in \
        done.stderr
    assert not (tmp_path / "data").exists()

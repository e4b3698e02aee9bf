"""`simguard serve --config FILE`: the daemon's settings from YAML or JSON, under the
SIMGUARD_* variables and the flags; a bad file is refused naming the key, before anything is
created."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from pydantic import ValidationError

from service.errors import InvalidValue
from service.settings import Settings

ROOT = Path(__file__).resolve().parents[2]


def test_a_settings_file_sits_under_the_environment_and_the_flags(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    yaml_file = tmp_path / "daemon.yaml"
    yaml_file.write_text("port: 9001\nmax-runs: 7\nlog_format: JSON\ndata_dir: /srv/sg\n")
    json_file = tmp_path / "daemon.json"
    json_file.write_text(json.dumps({"port": 9001, "max_runs": 7, "log_format": "json"}))
    for path in (yaml_file, json_file):
        s = Settings.build({}, path)
        assert (s.port, s.max_runs, s.log_format) == (9001, 7, "json")
    assert Settings.build({}, yaml_file).data_dir == Path("/srv/sg")

    monkeypatch.setenv("SIMGUARD_MAX_RUNS", "9")
    monkeypatch.setenv("SIMGUARD_PORT", "9003")
    s = Settings.build({"port": 9002, "host": None}, yaml_file)
    assert (s.port, s.max_runs, s.log_format, s.host) == (9002, 9, "json", "127.0.0.1")
    assert Settings.build({}, None).max_runs == 9  # no file: as before


def test_a_bad_settings_file_is_refused_naming_what_is_wrong(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("prot: 9001\n")
    with pytest.raises(ValidationError, match="prot"):
        Settings.build({}, bad)
    bad.write_text("- a list\n")
    with pytest.raises(InvalidValue, match="mapping") as info:
        Settings.build({}, bad)
    assert info.value.field == "config"
    with pytest.raises(InvalidValue, match="cannot be read"):
        Settings.build({}, tmp_path / "missing.yaml")
    bad.write_text("port: [\n")
    with pytest.raises(InvalidValue, match="not YAML: line 2"):
        Settings.build({}, bad)


def test_serve_with_a_bad_config_exits_at_once_and_creates_nothing(tmp_path: Path) -> None:
    bad = tmp_path / "daemon.yaml"
    bad.write_text("log_format: xml\n")
    data = tmp_path / "data"
    done = subprocess.run([sys.executable, "-m", "service.serve_cli", "serve", "--config",
                           str(bad), "--data-dir", str(data)], cwd=ROOT, capture_output=True,
                          text=True, timeout=30)
    assert done.returncode == 2, done.stderr
    assert "log_format" in done.stderr and "Traceback" not in done.stderr, done.stderr
    assert not data.exists()

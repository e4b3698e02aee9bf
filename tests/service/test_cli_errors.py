"""`simguard` as a user meets it: a bad value is one line naming the field and the value (exit
2, nothing created), and a missing data directory is named before anything heavy is loaded."""

from __future__ import annotations

from pathlib import Path

import pytest
from cli_support import heavy_imports, messages, simguard

BAD_TRAIN_VALUES = [
    (["--replay-capacity", "-5"], "replay_capacity: must be >= 2, got -5"),
    (["--gamma", "2"], "gamma: must be <= 1.0, got 2.0"),
    (["--env-kwargs", '{"size": [1]}'],
     "env_kwargs.size: must be a valid string or a valid integer or a valid number or a valid "
     "boolean, got [1]"),
    (["--replay-capacity", "1500"],
     "replay_capacity=1500 must be a multiple of block_size=1000"),
    (["--guard-detectors", "friction"],
     "guard_detectors='friction': unknown detector; known: ['instability', 'kinematics', "
     "'penetration', 'tunnelling', 'energy']"),
    (["--frames", "-1"], "frames=-1: must be >= 0"),
    (["--threads", "0"], "threads=0: must be >= 1 (or left out: automatic)"),
]


@pytest.mark.parametrize(("flags", "line"), BAD_TRAIN_VALUES)
def test_a_bad_train_value_is_one_line_with_field_and_value(tmp_path: Path, flags: list[str],
                                                            line: str) -> None:
    data = tmp_path / "data"
    proc = simguard("train", "CartPole-v1", "--frames", "1", "--data-dir", str(data), *flags)
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == [f"simguard train: error: {line}"]
    assert proc.stdout == ""
    assert not data.exists()  # refused before the data directory was touched


def test_a_value_argparse_cannot_read_is_one_line_too(tmp_path: Path) -> None:
    for flags, line in [
        (["--replay-capacity", "abc"], "argument --replay-capacity: invalid int value: 'abc'"),
        (["--env-kwargs", "[1]"], "argument --env-kwargs: expected a JSON object, got '[1]'"),
        (["--algo", "ppo"], "argument --algo: invalid choice: 'ppo' (choose from "),
    ]:
        proc = simguard("train", "CartPole-v1", "--frames", "1", "--data-dir",
                        str(tmp_path / "data"), *flags)
        assert proc.returncode == 2
        [only] = proc.stderr.splitlines()
        assert only.startswith(f"simguard train: error: {line}")
        assert only.endswith(" (see simguard train --help)")
    assert not (tmp_path / "data").exists()


def test_a_bad_serve_setting_names_field_and_value(tmp_path: Path) -> None:
    proc = simguard("serve", "--port", "70000", "--data-dir", str(tmp_path / "data"))
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == [
        "simguard serve: error: port: must be <= 65535, got 70000"]
    assert "errors.pydantic.dev" not in proc.stderr


@pytest.mark.parametrize("command", [["runs"], ["restore", "abc123", "--frame", "10"]])
def test_a_missing_data_dir_is_named_before_anything_heavy_loads(tmp_path: Path,
                                                                 command: list[str]) -> None:
    missing = tmp_path / "no" / "such"
    proc, heavy = heavy_imports(*command, "--data-dir", str(missing))
    assert proc.returncode == 2
    assert messages(proc) == [
        f"simguard {command[0]}: error: data_dir={str(missing)!r}: no such directory"]
    assert heavy == set()
    assert not missing.exists()


def test_resume_in_a_missing_data_dir_is_named_before_torch_loads(tmp_path: Path) -> None:
    missing = tmp_path / "nope"
    proc, heavy = heavy_imports("train", "--resume", "abc123", "--frames", "10", "--data-dir",
                                str(missing))
    assert proc.returncode == 2
    assert messages(proc) == [
        f"simguard train: error: data_dir={str(missing)!r}: no such directory"]
    assert "torch" not in heavy  # train's flags come from RunConfig: mujoco is loaded
    assert not missing.exists()


def test_runs_in_an_empty_directory_says_so(tmp_path: Path) -> None:
    proc = simguard("runs", "--data-dir", str(tmp_path))
    assert proc.returncode == 0
    assert proc.stdout == "" and proc.stderr.strip() == f"no runs in {tmp_path}"

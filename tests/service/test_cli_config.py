"""`simguard train --config FILE` (RunConfig's fields as JSON or YAML) and `--env-kwargs`: the
file's values are the run's, a flag overrides the file, and a bad file is one line naming it."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path
from typing import Any

import yaml
from cli_support import simguard

from service import RunConfig
from service.presets import preset_config


def stored_config(data: Path) -> dict[str, Any]:
    """The config of the only run in data, as its Run store holds it."""
    conn = sqlite3.connect(f"file:{data / 'simguard.db'}?mode=ro", uri=True)
    try:
        [(text,)] = conn.execute("SELECT config FROM runs").fetchall()
    finally:
        conn.close()
    return dict(json.loads(text))


def test_a_json_config_file_is_the_run_and_flags_override_it(tmp_path: Path) -> None:
    config = RunConfig(env_id="CartPole-v1", seed=7, algo="dueling_dqn", loss="mse",
                       gamma=0.9, hidden_sizes=(24, 12), replay_capacity=600, block_size=200,
                       learning_starts=50, batch_size=16)
    path = tmp_path / "run.json"
    path.write_text(config.model_dump_json())
    data = tmp_path / "data"
    proc = simguard("train", "--config", str(path), "--frames", "0", "--data-dir", str(data),
                    "--gamma", "0.8", "--seed", "11")
    assert proc.returncode == 0, proc.stderr
    got = stored_config(data)
    assert got["env_id"] == "CartPole-v1"  # from the file: no env id was given
    assert (got["algo"], got["loss"], got["hidden_sizes"]) == ("dueling_dqn", "mse", [24, 12])
    assert (got["replay_capacity"], got["block_size"]) == (600, 200)
    assert (got["gamma"], got["seed"]) == (0.8, 11)  # the flags win


def test_the_headline_preset_launches_from_a_yaml_file_with_env_kwargs(tmp_path: Path) -> None:
    preset = preset_config("simguard/ThinWall-v0", seed=2)
    path = tmp_path / "thinwall.yaml"
    path.write_text(yaml.safe_dump(preset.model_dump(mode="json", exclude_defaults=True)))
    data = tmp_path / "data"
    proc = simguard("train", "--config", str(path), "--frames", "0", "--data-dir", str(data))
    assert proc.returncode == 0, proc.stderr
    got = stored_config(data)
    assert got["env_kwargs"] == {"random_start_fraction": 0.5}
    want = preset.model_dump(mode="json")
    for name in ("env_id", "seed", "gamma", "lr", "hidden_sizes", "replay_capacity",
                 "block_size", "epsilon_decay_frames", "glitch_terminal"):
        assert got[name] == want[name], name

    # --env-kwargs replaces the file's
    again = tmp_path / "again"
    proc = simguard("train", "--config", str(path), "--frames", "0", "--data-dir", str(again),
                    "--env-kwargs", '{"random_start_fraction": 0.25}')
    assert proc.returncode == 0, proc.stderr
    assert stored_config(again)["env_kwargs"] == {"random_start_fraction": 0.25}


def test_env_kwargs_reach_the_env(tmp_path: Path) -> None:
    proc = simguard("train", "simguard/ThinWall-v0", "--frames", "0", "--data-dir",
                    str(tmp_path / "data"), "--env-kwargs", '{"no_such_kwarg": 1}')
    assert proc.returncode == 2
    [line] = proc.stderr.splitlines()
    assert line.startswith("simguard train: error: env_id='simguard/ThinWall-v0': ")
    assert "no_such_kwarg" in line


def test_a_bad_config_file_is_one_line_naming_it(tmp_path: Path) -> None:
    data = tmp_path / "data"
    cases: list[tuple[str, str, str]] = [
        ("extra.yaml", "env_id: CartPole-v1\nfoo: 1\n", "foo: not a field of RunConfig, got 1"),
        ("bad.yaml", "env_id: CartPole-v1\ngamma: [\n", "config='{p}': not YAML: line 3: "),
        ("list.yaml", "- CartPole-v1\n", "config='{p}': must hold RunConfig's fields as a "
                                          "mapping, not list"),
        ("bad.json", '{"env_id": ', "config='{p}': not JSON: "),
        ("noenv.yaml", "gamma: 0.5\n", "env_id=None: give the env id"),
        ("value.yaml", "env_id: CartPole-v1\ngamma: 1.5\n", "gamma: must be <= 1.0, got 1.5"),
    ]
    for name, text, line in cases:
        path = tmp_path / name
        path.write_text(text)
        proc = simguard("train", "--config", str(path), "--frames", "0", "--data-dir",
                        str(data))
        assert proc.returncode == 2, name
        [only] = proc.stderr.splitlines()
        assert only.startswith("simguard train: error: " + line.format(p=path)), only
    proc = simguard("train", "--config", str(tmp_path / "missing.yaml"), "--frames", "0",
                    "--data-dir", str(data))
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == [
        f"simguard train: error: config='{tmp_path / 'missing.yaml'}': cannot be read: "
        "No such file or directory"]
    assert not data.exists()

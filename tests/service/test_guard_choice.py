"""A run chooses its guard: an inline or file profile, a detector selection, a calibration;
each stored with the run, so a reopened run uses exactly the same thresholds."""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from pydantic import ValidationError
from service_support import small_config

from scenes import THINWALL_ID
from service import Run
from service.cli import build_parser, main
from service.errors import InvalidValue
from service.train_cli import config_from

FAST = dict(on_violation="alert", learning_starts=10**6)  # act only: no training cost
NO_TUNNELLING = ("instability", "penetration", "energy")


def _detected(run: Run, frames: int) -> Counter[str]:
    run.step(frames)
    return Counter(v.violation.detector for v in run.violations())


def test_an_inline_profile_is_what_the_guard_uses(make_run: Callable[..., Run]) -> None:
    default = make_run(env_id="Hopper-v5", **FAST)
    assert default.config.guard_profile["source"] == "shipped"
    assert _detected(default, 300)["energy"] == 0
    tight = make_run(env_id="Hopper-v5", guard_profile={"energy_tol_j": 1e-6}, **FAST)
    assert tight.guard.profile.energy_tol_j == 1e-6 and tight.guard.profile.source == "inline"
    assert _detected(tight, 300)["energy"] > 0


def test_a_detector_selection_turns_a_detector_off(make_run: Callable[..., Run]) -> None:
    assert _detected(make_run(env_id=THINWALL_ID, seed=0, **FAST), 1000)["tunnelling"] > 0
    run = make_run(env_id=THINWALL_ID, seed=0, guard_detectors=NO_TUNNELLING, **FAST)
    assert run.guard.guard_config.detectors == NO_TUNNELLING
    assert _detected(run, 1000)["tunnelling"] == 0


def test_calibration_is_stored_once_and_deterministic(tmp_path: Path) -> None:
    data = tmp_path / "data"
    config = small_config(env_id="Hopper-v5", seed=4, calibrate_steps=200, **FAST)
    with Run.create(config, data) as run:
        profile, run_id = run.config.guard_profile, run.id
        assert profile["source"] == "calibrated" and profile["calibration"]["steps"] == 200
        assert run.config.calibrate_steps == 0  # done: the run now holds its result
        assert run.guard.profile.energy_tol_j == profile["energy_tol_j"]
        run.step(100)
    with Run.open(data, run_id) as reopened:
        assert reopened.config.guard_profile == profile
        assert reopened.guard.profile.energy_tol_j == profile["energy_tol_j"]
    with Run.create(config, data) as again:
        assert again.config.guard_profile == profile


def test_a_profile_file_is_read_once(tmp_path: Path) -> None:
    data, path = tmp_path / "data", tmp_path / "tight.json"
    path.write_text(json.dumps({"energy_tol_j": 0.5, "penetration_floor_m": 0.01}))
    with Run.create(small_config(env_id="Hopper-v5", guard_profile=str(path), **FAST),
                    data) as run:
        run_id = run.id
        assert run.config.guard_profile["source"] == "file"
        assert run.config.guard_profile["energy_tol_j"] == 0.5
        run.step(150)
    path.unlink()  # gone: the run holds the content, not the path
    with Run.open(data, run_id) as run:
        assert run.guard.profile.energy_tol_j == 0.5
        assert run.guard.profile.penetration_floor_m == 0.01
        run.step(50)


def test_an_unreadable_profile_file_names_the_field(make_run: Callable[..., Run],
                                                    tmp_path: Path) -> None:
    with pytest.raises(InvalidValue, match="guard_profile=.*cannot read"):
        make_run(env_id="Hopper-v5", guard_profile=str(tmp_path / "missing.json"))
    bad = tmp_path / "bad.json"
    bad.write_text('{"energy_tol_j": -2}')
    with pytest.raises(InvalidValue, match=r"guard_profile\.energy_tol_j=-2"):
        make_run(env_id="Hopper-v5", guard_profile=str(bad))


@pytest.mark.parametrize(("overrides", "message"), [
    ({"guard_profile": {"no_such_threshold": 1.0}}, r"guard_profile\.no_such_threshold=1\.0"),
    ({"guard_profile": {"energy_tol_j": -1.0}}, r"guard_profile\.energy_tol_j=-1\.0"),
    ({"guard_profile": {"huge": "big"}}, r"guard_profile\.huge='big'"),
    ({"guard_detectors": ("energy", "friction")}, "guard_detectors='friction'"),
    ({"guard_detectors": ()}, r"guard_detectors=\(\).*guard=false"),
    ({"calibrate_steps": 5}, "calibrate_steps=5"),
    ({"calibrate_steps": -1}, "calibrate_steps"),
    ({"calibrate_steps": 100, "guard_profile": {"energy_tol_j": 1.0}},
     "calibrate_steps=100.*one or the other"),
    ({"guard": False, "guard_profile": "p.json"}, "guard_profile='p.json'.*guard=False"),
    ({"guard": False, "guard_detectors": ("energy",)}, "guard_detectors.*guard=False"),
    ({"guard": False, "calibrate_steps": 50}, "calibrate_steps=50.*guard=False"),
])
def test_bad_guard_choices_name_field_and_value(overrides: dict[str, Any],
                                                message: str) -> None:
    with pytest.raises(ValidationError, match=message):
        small_config(env_id="Hopper-v5", **overrides)


@pytest.mark.parametrize("overrides", [
    {"guard_profile": {"energy_tol_j": 1.0}}, {"guard_detectors": ("energy",)},
    {"calibrate_steps": 20}])
def test_guard_choices_on_a_non_mujoco_env_are_refused(make_run: Callable[..., Run],
                                                       overrides: dict[str, Any]) -> None:
    name = next(iter(overrides))
    with pytest.raises(InvalidValue, match=f"{name}=.*CartPole-v1 is not one") as err:
        make_run(env_id="CartPole-v1", **overrides)
    assert err.value.field == name


def test_train_and_scan_flags_parse(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    parser = build_parser()
    args = parser.parse_args(["train", "Hopper-v5", "--frames", "1", "--data-dir", "d",
                              "--guard-profile", '{"energy_tol_j": 2.0}',
                              "--guard-detectors", "energy,instability"])
    config = config_from(args)
    assert config.guard_profile["energy_tol_j"] == 2.0
    assert config.guard_detectors == ("instability", "energy")
    args = parser.parse_args(["train", "Hopper-v5", "--frames", "1", "--data-dir", "d",
                              "--guard-profile", "p.json", "--calibrate-steps", "0"])
    assert config_from(args).guard_profile == "p.json"
    args = parser.parse_args(["train", "Hopper-v5", "--frames", "1", "--data-dir", "d",
                              "--calibrate-steps", "30"])
    assert config_from(args).calibrate_steps == 30
    args = parser.parse_args(["scan", "Hopper-v5", "--profile", "p.json",
                              "--detectors", "energy"])
    assert args.profile == "p.json" and args.detectors == ("energy",)

    data = str(tmp_path / "data")
    assert main(["train", "Hopper-v5", "--frames", "100", "--data-dir", data,
                 "--replay-capacity", "400", "--block-size", "100", "--hidden-sizes", "16",
                 "--learning-starts", "1000000", "--calibrate-steps", "50",
                 "--guard-detectors", "energy"]) == 0
    assert "frame 100" in capsys.readouterr().out
    assert main(["train", "Hopper-v5", "--frames", "1", "--data-dir", data,
                 "--guard-detectors", "friction"]) == 2
    assert "guard_detectors='friction'" in capsys.readouterr().err
    path = tmp_path / "p.json"
    path.write_text('{"energy_tol_j": 1e-6}')
    assert main(["scan", "Hopper-v5", "--steps", "200", "--profile", str(path),
                 "--detectors", "energy"]) == 0
    table = capsys.readouterr().out
    assert "violations: energy" in table and "violations: energy       0" not in table

import json

import gymnasium as gym
import pytest

from detectors import PhysicsGuard, Profile, shipped_profile, shipped_profiles
from detectors.calibrate import calibrate
from detectors.profiles.build import KNOWN_ENVS


def test_calibration_round_trip(tmp_path):
    profile = calibrate(gym.make("Hopper-v5"), 400, seed=3)
    assert profile.source == "calibrated" and profile.model == "Hopper-v5"
    assert profile.calibration["steps"] == 400
    assert profile.calibration["max_depth_over_pair_size"]["ground"] > 0.0  # it saw contacts
    path = profile.save(tmp_path / "hopper.json")
    assert Profile.load(path) == profile
    assert json.loads(path.read_text())["energy_tol_j"] == profile.energy_tol_j


def test_calibration_is_deterministic_for_a_seed():
    a = calibrate(gym.make("InvertedPendulum-v5"), 200, seed=7)
    b = calibrate(gym.make("InvertedPendulum-v5"), 200, seed=7)
    assert a == b


def test_calibrated_profile_drives_the_guard():
    profile = Profile(model="Hopper-v5", energy_tol_j=123.0)
    from detectors import GuardConfig

    env = PhysicsGuard(gym.make("Hopper-v5"), GuardConfig(profile=profile))
    assert env.suite.energy.tol_j == 123.0


def test_shipped_profiles_cover_the_eleven_envs():
    profiles = shipped_profiles()
    assert set(KNOWN_ENVS) <= set(profiles)
    for env_id in KNOWN_ENVS:
        prof = shipped_profile(env_id)
        assert prof is not None and prof.source == "calibrated"
        assert prof.calibration["steps"] >= 10000
    assert shipped_profile("NoSuchEnv-v0") is None


def test_guard_uses_the_shipped_profile_by_env_id():
    env = PhysicsGuard(gym.make("Ant-v5"))
    assert env.profile == shipped_profile("Ant-v5")


def test_corrupt_profile_names_the_file(tmp_path):
    bad = tmp_path / "broken.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="broken.json is not valid JSON"):
        Profile.load(bad)
    bad.write_text('{"energy_tol_j": -1}')
    with pytest.raises(ValueError, match="energy_tol_j must be a finite number > 0, got -1"):
        Profile.load(bad)
    bad.write_text('{"bogus": 1}')
    with pytest.raises(ValueError, match="unknown fields \\['bogus'\\]"):
        Profile.load(bad)


def test_calibrate_rejects_bad_arguments():
    with pytest.raises(ValueError, match="steps must be >= 10, got 3"):
        calibrate(gym.make("Hopper-v5"), 3)
    with pytest.raises(ValueError, match="margin must be >= 1, got 0.5"):
        calibrate(gym.make("Hopper-v5"), 100, margin=0.5)

from __future__ import annotations

import pytest
from pydantic import ValidationError

from service import RunConfig


@pytest.mark.parametrize(("field", "value"), [
    ("gamma", 1.5), ("lr", 0.0), ("batch_size", 0), ("algo", "ppo"), ("loss", "l1"),
    ("epsilon_start", 2.0), ("on_violation", "ignore"), ("restore_mode", "fuzzy"),
    ("hidden_sizes", ()), ("action_bins", 1), ("block_size", 0),
])
def test_invalid_value_is_rejected_naming_the_field(field: str, value: object) -> None:
    with pytest.raises(ValidationError) as err:
        RunConfig(env_id="CartPole-v1", **{field: value})
    assert field in str(err.value)


def test_capacity_must_be_whole_blocks_and_hold_two() -> None:
    with pytest.raises(ValidationError, match="replay_capacity=1500 must be a multiple"):
        RunConfig(env_id="CartPole-v1", replay_capacity=1500, block_size=1000)
    with pytest.raises(ValidationError, match="at least two blocks"):
        RunConfig(env_id="CartPole-v1", replay_capacity=1000, block_size=1000)


def test_unknown_field_and_epsilon_order_rejected() -> None:
    with pytest.raises(ValidationError, match="learning_rate"):
        RunConfig(env_id="CartPole-v1", learning_rate=1e-3)
    with pytest.raises(ValidationError, match=r"epsilon_end=0\.5 must not exceed"):
        RunConfig(env_id="CartPole-v1", epsilon_start=0.1, epsilon_end=0.5)


def test_config_is_frozen_and_round_trips_json() -> None:
    c = RunConfig(env_id="Hopper-v5", hidden_sizes=(32, 32), seed=7)
    assert RunConfig.model_validate_json(c.model_dump_json()) == c
    with pytest.raises(ValidationError):
        c.seed = 8  # type: ignore[misc]


def test_presets_default_a_box_env_to_sac_and_a_discrete_one_to_dqn() -> None:
    from service.presets import preset_config

    hopper = preset_config("Hopper-v5")
    assert (hopper.algo, hopper.hidden_sizes, hopper.batch_size, hopper.lr) == (
        "sac", (256, 256), 256, 3e-4)
    assert preset_config("CartPole-v1").algo == "double_dqn"
    assert preset_config("simguard/ThinWall-v0").algo == "double_dqn"

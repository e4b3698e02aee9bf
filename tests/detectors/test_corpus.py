"""The robot corpus (bench/robots): cheap models and every feature scene reset
deterministically, step, and carry no registered gym id (the guard must learn nothing from it)."""

from __future__ import annotations

import numpy as np
import pytest

from bench.robots import CORPUS, ModelSpec, make_env, spec

SCENES = [s for s in CORPUS if s.package == "simguard-scenes"]
CHEAP = ["dmc/cartpole", "dmc/cheetah", "metaworld/reach_v3", "myo/elbow"]


def _check(ms: ModelSpec) -> None:
    env = make_env(ms, max_episode_steps=50)
    try:
        assert env.spec is None or not getattr(env.spec, "id", None)
        obs_a, _ = env.reset(seed=7)
        obs_b, _ = env.reset(seed=7)
        np.testing.assert_array_equal(obs_a, obs_b)
        obs_c, _ = env.reset(seed=8)
        assert not np.array_equal(obs_a, obs_c)
        model = env.unwrapped.model
        assert obs_a.shape == (model.nq + model.nv,)
        assert env.action_space.shape == (model.nu,)
        rng = np.random.default_rng(0)
        for _ in range(20):
            action = rng.uniform(env.action_space.low, env.action_space.high).astype(np.float32)
            obs, reward, terminated, _, _ = env.step(action)
            assert reward == 0.0 and not terminated
            assert np.all(np.isfinite(obs))
    finally:
        env.close()


@pytest.mark.parametrize("ms", SCENES, ids=[s.name for s in SCENES])
def test_feature_scene_resets_deterministically_and_steps(ms: ModelSpec) -> None:
    _check(ms)


@pytest.mark.parametrize("name", CHEAP)
def test_package_model_resets_deterministically_and_steps(name: str) -> None:
    # the optional `models` extra may be absent: CORPUS then simply lacks the model
    if name not in {s.name for s in CORPUS}:
        pytest.skip(f"{name}: its package (pip install -e .[models]) is not installed")
    _check(spec(name))


def test_all_feature_scenes_are_in_the_corpus() -> None:
    assert len(SCENES) >= 8

import gymnasium as gym
import numpy as np
import pytest

from detectors import GuardConfig, PhysicsGuard, Violation
from tests.detectors.helpers import inject_mid_step


def _trajectory(env: gym.Env, seed: int, steps: int) -> list:
    rng = np.random.default_rng(seed)
    out = []
    obs, _ = env.reset(seed=seed)
    out.append(obs.tobytes())
    space = env.action_space
    for _ in range(steps):
        obs, reward, term, trunc, _ = env.step(rng.uniform(space.low, space.high)
                                               .astype(space.dtype))
        out.append((obs.tobytes(), float(reward), term, trunc))
        if term or trunc:
            obs, _ = env.reset()
            out.append(obs.tobytes())
    return out


@pytest.mark.parametrize("env_id", ["Hopper-v5", "Ant-v5", "Humanoid-v5", "HalfCheetah-v5"])
def test_guarded_and_raw_trajectories_are_bit_identical(env_id):
    raw = _trajectory(gym.make(env_id), seed=5, steps=300)
    guarded = _trajectory(PhysicsGuard(gym.make(env_id)), seed=5, steps=300)
    assert guarded == raw


def test_reset_reports_no_violations_and_steps_count_frames():
    env = PhysicsGuard(gym.make("Hopper-v5"))
    _, info = env.reset(seed=0)
    assert info["violations"] == []
    for _ in range(3):
        _, _, _, _, info = env.step(env.action_space.sample())
        assert isinstance(info["violations"], list)
    assert env.frame == 3


def test_violation_frames_are_the_guards_step_count():
    env = PhysicsGuard(gym.make("Hopper-v5"))
    env.reset(seed=0)
    for _ in range(4):
        env.step(np.zeros(3, dtype=np.float32))
    inject_mid_step(env, lambda m, d: d.qvel.__setitem__(slice(None), d.qvel + 3.0))
    _, _, _, _, info = env.step(np.zeros(3, dtype=np.float32))
    assert info["violations"] and all(v.frame == 4 for v in info["violations"])
    assert all(isinstance(v, Violation) for v in info["violations"])
    assert env.counts["energy"] == 1


def test_guard_refuses_an_env_without_mujoco():
    with pytest.raises(TypeError, match="needs a MuJoCo env.*CartPoleEnv"):
        PhysicsGuard(gym.make("CartPole-v1"))


def test_guard_config_rejects_unknown_detector():
    with pytest.raises(ValueError, match="unknown names \\['warp'\\]"):
        GuardConfig(detectors=("energy", "warp"))


def test_guard_works_inside_a_vector_env():
    envs = gym.vector.SyncVectorEnv(
        [lambda: PhysicsGuard(gym.make("Hopper-v5")) for _ in range(2)])
    envs.reset(seed=0)
    for _ in range(50):
        _, _, _, _, infos = envs.step(envs.action_space.sample())
        assert "violations" in infos
        assert len(infos["violations"]) == 2
    envs.close()


def test_guard_works_inside_an_async_vector_env():
    envs = gym.vector.AsyncVectorEnv(
        [lambda: PhysicsGuard(gym.make("Hopper-v5")) for _ in range(2)])
    envs.reset(seed=0)
    for _ in range(20):
        _, _, _, _, infos = envs.step(envs.action_space.sample())
        assert len(infos["violations"]) == 2
    envs.close()


def test_extra_detectors_run_and_name_themselves():
    def always(prev, cur, action):
        return [Violation("custom", cur.frame, 2.0, "always")]

    env = PhysicsGuard(gym.make("Hopper-v5"), GuardConfig(extra=(always,)))
    env.reset(seed=0)
    _, _, _, _, info = env.step(env.action_space.sample())
    assert [v.detector for v in info["violations"]] == ["custom"]


@pytest.mark.parametrize("env_id", ["Hopper-v5", "Humanoid-v5", "Ant-v5"])
def test_shortcut_never_hides_a_finding(env_id):
    """clean_at_a_glance may only say clean when running every detector finds nothing."""
    env = PhysicsGuard(gym.make(env_id))
    suite = env.suite
    rng = np.random.default_rng(1)
    env.reset(seed=1)
    space = env.action_space
    shortcuts = 0
    for i in range(400):
        if i % 25 == 10:  # sprinkle real faults so that both answers occur
            kick = float(rng.uniform(1, 20))
            inject_mid_step(env, lambda m, d, k=kick: d.qvel.__setitem__(0, d.qvel[0] + k))
        prev = env.snapshot
        action = rng.uniform(space.low, space.high).astype(space.dtype)
        obs, reward, term, trunc, _ = env.step(action)
        cur = env.snapshot
        full = suite.run_all(prev, cur, action, obs, reward)
        if suite.clean_at_a_glance(prev, cur, action, obs, reward):
            shortcuts += 1
            assert full == []
        if term or trunc:
            env.reset()
    assert shortcuts > 200

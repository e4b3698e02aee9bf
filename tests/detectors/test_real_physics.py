"""Each detector against a real MuJoCo glitch and against clean running of the same model."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from detectors import PhysicsGuard
from tests.detectors.helpers import BallWallEnv, inject_mid_step

HOPPER_ROOTZ = 1  # qpos index of Hopper's root height (slide joint)


def _run_clean(env_id: str, steps: int, seed: int, zero: bool = False) -> list:
    env = PhysicsGuard(gym.make(env_id))
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    found = []
    space = env.action_space
    for _ in range(steps):
        action = np.zeros(space.shape) if zero else rng.uniform(space.low, space.high)
        _, _, term, trunc, info = env.step(action.astype(space.dtype))
        found += info["violations"]
        if term or trunc:
            env.reset()
    return found


@pytest.mark.parametrize("env_id", ["Hopper-v5", "Ant-v5", "HalfCheetah-v5"])
def test_clean_running_has_no_violations(env_id):
    assert _run_clean(env_id, 600, seed=11) == []
    assert _run_clean(env_id, 200, seed=12, zero=True) == []


def _hopper_after(steps: int, seed: int = 3) -> PhysicsGuard:
    env = PhysicsGuard(gym.make("Hopper-v5"))
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        env.step(rng.uniform(-1, 1, 3).astype(np.float32))
    return env


def _step_with(env: PhysicsGuard, fault, substep: int = 2) -> list:
    inject_mid_step(env, fault, substep)
    _, _, _, _, info = env.step(np.zeros(3, dtype=np.float32))
    return info["violations"]


def test_penetration_flags_a_body_teleported_into_the_floor():
    env = _hopper_after(5)

    def sink(model, data):
        data.qpos[HOPPER_ROOTZ] -= 0.3

    found = _step_with(env, sink)
    # the jump itself comes first: no velocity moved the root down 0.3 m
    assert [v.detector for v in found][:2] == ["kinematics", "penetration"]
    assert all(v.frame == 5 for v in found)
    assert abs(found[0].evidence["unexplained"] + 0.3) < 0.01
    assert found[1].evidence["depth_m"] > 0.15


def test_energy_flags_a_velocity_kick():
    env = _hopper_after(5)

    def kick(model, data):
        data.qvel[:] += 3.0  # every dof 3 m/s or rad/s faster: ~+100 J on a 16 kg hopper

    found = _step_with(env, kick)
    assert [v.detector for v in found] == ["energy"]
    assert found[0].evidence["residual_j"] > 10.0


def test_instability_sees_nan_state_despite_mujoco_silent_reset():
    env = _hopper_after(5)

    def poison(model, data):
        data.qvel[2] = np.nan

    found = _step_with(env, poison)
    base = env.unwrapped
    assert np.isfinite(base.data.qpos).all(), "MuJoCo should have reset the state silently"
    kinds = {v.evidence["kind"] for v in found}
    assert found[0].detector == "instability" and "auto_reset" in kinds


def test_instability_sees_nan_control_written_mid_step():
    env = _hopper_after(5)

    def poison(model, data):
        data.ctrl[1] = np.nan

    found = _step_with(env, poison)
    assert found[0].detector == "instability"
    assert {"state", "warning"} <= {v.evidence["kind"] for v in found}


def test_instability_sees_large_timestep_blow_up():
    env = PhysicsGuard(gym.make("Humanoid-v5"))
    env.unwrapped.model.opt.timestep *= 10
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    flagged = 0
    for _ in range(100):
        _, _, term, trunc, info = env.step(rng.uniform(-0.4, 0.4, 17).astype(np.float32))
        flagged += any(v.detector == "instability" for v in info["violations"])
        if term or trunc:
            env.reset()
    assert flagged >= 1


def _ball_run(speed: float, dt: float) -> tuple[set, float, float]:
    env = PhysicsGuard(BallWallEnv(speed, dt))
    env.reset()
    flags, deepest_x = set(), 0.0
    for _ in range(int(0.3 / (speed * dt)) + int(0.1 / dt)):
        _, _, _, _, info = env.step(np.zeros(0))
        flags |= {v.detector for v in info["violations"]}
        deepest_x = max(deepest_x, env.unwrapped.ball_x)
    return flags, env.unwrapped.ball_x, deepest_x


@pytest.mark.parametrize(("speed", "dt"), [(20.0, 0.01), (40.0, 0.002), (5.0, 0.002)])
def test_tunnelling_flags_a_ball_crossing_a_thin_wall(speed, dt):
    flags, final_x, _ = _ball_run(speed, dt)
    assert final_x > 0.305, "the physics should let this ball through"
    assert "tunnelling" in flags


@pytest.mark.parametrize(("speed", "dt"), [(1.0, 0.01), (2.0, 0.002), (3.0, 0.002)])
def test_clean_bounce_is_not_flagged(speed, dt):
    flags, final_x, deepest_x = _ball_run(speed, dt)
    assert final_x < 0.295 and deepest_x < 0.295, "the ball should bounce off the wall"
    assert flags == set()


def test_ant_reset_pose_is_not_a_violation():
    env = PhysicsGuard(gym.make("Ant-v5"))
    for seed in range(30):
        env.reset(seed=seed)
        _, _, _, _, info = env.step(np.zeros(8, dtype=np.float32))
        assert info["violations"] == [], (seed, [v.message for v in info["violations"]])


def test_static_model_facts_match_mujoco_collision_filter():
    env = PhysicsGuard(gym.make("Humanoid-v5"))
    facts = env.facts
    model = env.unwrapped.model
    # the floor collides with every body geom; a geom never with itself or its parent body
    floor = 0
    assert facts.collide[floor, 1:].all()
    child = next(g for g in range(model.ngeom) if model.body_parentid[model.geom_bodyid[g]] > 0)
    parent_geoms = np.flatnonzero(
        model.geom_bodyid == model.body_parentid[model.geom_bodyid[child]])
    assert not facts.collide[child, parent_geoms].any()
    assert not facts.collide.diagonal().any()
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor") == floor

"""The benchmark's labels are physics: each injected fault changes MuJoCo's state as labelled."""

from __future__ import annotations

import sys
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from bench.faults import TELEPORT_DEPTH_M, FaultInjector
from bench.scenes import WALL_HALF, ThinWallEnv
from detectors import PhysicsGuard


def _run(env_id: str, steps: int, seed: int, fault: str | None = None,
         scale: float = 1.0) -> tuple[gym.Env, FaultInjector, dict[str, float]]:
    """`steps` random-action steps; the last one carries `fault`. Returns the env, injector and
    what the last step changed (time before/after, energy before/after). The injector is
    installed after the guard, as the benchmark does, and the steps go through the guard."""
    env = PhysicsGuard(gym.make(env_id))
    inj = FaultInjector(env)
    d, m = env.unwrapped.data, env.unwrapped.model
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    for _ in range(steps - 1):
        env.step(rng.uniform(env.action_space.low, env.action_space.high))
    before = {"time": float(d.time), "energy": _energy(m, d)}
    if fault:
        inj.arm(fault, np.random.default_rng(seed + 1), scale)
    env.step(rng.uniform(env.action_space.low, env.action_space.high))
    return env, inj, {**{f"{k}_before": v for k, v in before.items()},
                      "time_after": float(d.time), "energy_after": _energy(m, d)}


def _energy(m: mujoco.MjModel, d: mujoco.MjData) -> float:
    scratch = mujoco.MjData(m)
    scratch.qpos[:], scratch.qvel[:] = d.qpos, d.qvel
    m.opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_ENERGY)
    mujoco.mj_forward(m, scratch)
    return float(scratch.energy.sum())


def _floor_depth(env: gym.Env) -> float:
    d, m = env.unwrapped.data, env.unwrapped.model
    floor = m.geom("floor").id
    c = d.contact
    on = (c.geom[:, 0] == floor) | (c.geom[:, 1] == floor)
    depth = (c.includemargin - c.dist)[on]
    return float(depth.max()) if depth.size else 0.0


def test_unarmed_injector_keeps_the_trajectory_bit_identical() -> None:
    plain = gym.make("Hopper-v5")
    plain.reset(seed=3)
    rng = np.random.default_rng(3)
    for _ in range(30):
        plain.step(rng.uniform(plain.action_space.low, plain.action_space.high))
    env, _, _ = _run("Hopper-v5", 30, 3)
    assert np.array_equal(env.unwrapped.data.qpos, plain.unwrapped.data.qpos)
    assert np.array_equal(env.unwrapped.data.qvel, plain.unwrapped.data.qvel)
    # The replacement lives on the instance only.
    assert "_step_mujoco_simulation" not in vars(plain.unwrapped)


def test_injector_runs_the_step_installed_before_it() -> None:
    """A wrapper of `_step_mujoco_simulation` installed first (as the guard's is) sees every
    substep of a split step, the NaN ctrl included, and mj_step is never called around it."""
    env = gym.make("Hopper-v5")
    base = env.unwrapped
    seen: list[tuple[int, bool]] = []
    inner = base._step_mujoco_simulation

    def metered(ctrl: np.ndarray, n_frames: int) -> None:
        seen.append((n_frames, bool(np.isnan(ctrl).any())))
        inner(ctrl, n_frames)

    base._step_mujoco_simulation = metered
    inj = FaultInjector(env)
    env.reset(seed=1)
    env.step(np.zeros(3))
    assert seen == [(4, False)]
    seen.clear()
    inj.arm("nan_ctrl", np.random.default_rng(2))
    env.step(np.zeros(3))
    assert inj.last is not None
    j = inj.last.substep
    assert seen == [(j, False), (4 - j, True)]


def test_fault_goes_between_substeps() -> None:
    env, inj, t = _run("Humanoid-v5", 5, 7, "nan_ctrl")
    last = inj.last
    assert last is not None and 1 <= last.substep <= last.n_frames - 1
    h = env.unwrapped.model.opt.timestep
    assert last.time == pytest.approx(t["time_before"] + last.substep * h, abs=1e-12)


@pytest.mark.parametrize("env_id", ["Hopper-v5", "Humanoid-v5"])
def test_teleport_drives_the_robot_into_the_floor(env_id: str) -> None:
    clean, _, _ = _run(env_id, 10, 11)
    env, inj, _ = _run(env_id, 10, 11, "teleport")
    assert inj.last is not None
    assert TELEPORT_DEPTH_M[0] <= inj.last.details["depth_m"] <= TELEPORT_DEPTH_M[1]
    assert _floor_depth(clean) < 0.05
    assert _floor_depth(env) > 0.1  # contact pushes back over the remaining substeps


@pytest.mark.parametrize("env_id", ["Hopper-v5", "Ant-v5", "Reacher-v5"])
def test_kick_adds_energy(env_id: str) -> None:
    _, _, clean = _run(env_id, 10, 5)
    _, inj, kicked = _run(env_id, 10, 5, "kick")
    assert inj.last is not None
    details = inj.last.details
    gain = details["energy_after_j"] - details["energy_before_j"]
    assert gain > 0.5 * details["kick_ke_j"] > 0
    assert details["dv_mps"] == pytest.approx(inj.scales.robot_size / inj.scales.step_time)
    assert kicked["energy_after"] - clean["energy_after"] > 0.2 * details["kick_ke_j"]


def test_nan_state_makes_mujoco_reset_silently() -> None:
    env, inj, t = _run("Hopper-v5", 8, 2, "nan_state")
    assert inj.last is not None and inj.last.details["part"] in ("qpos", "qvel")
    expected = env.unwrapped.frame_skip * env.unwrapped.model.opt.timestep
    assert abs(t["time_after"] - t["time_before"] - expected) > 1e-6
    assert np.isfinite(env.unwrapped.data.qpos).all()  # the reset hides it


def test_nan_ctrl_reaches_mujoco() -> None:
    env, _, _ = _run("Ant-v5", 8, 2, "nan_ctrl")
    d = env.unwrapped.data
    assert np.isnan(d.ctrl).sum() == 1
    assert d.warning[int(mujoco.mjtWarning.mjWARN_BADCTRL)].number > 0


def test_teleport_is_refused_without_a_floor() -> None:
    inj = FaultInjector(gym.make("InvertedPendulum-v5"))
    assert not inj.supports("teleport")
    with pytest.raises(ValueError, match="not meaningful"):
        inj.arm("teleport", np.random.default_rng(1))


def test_thin_wall_ground_truth_is_the_sphere_path() -> None:
    from bench.scenes import shoot

    env = PhysicsGuard(ThinWallEnv(0.01, "Euler"))
    slow = shoot(env, 1.0, -0.04)
    fast = shoot(env, 30.0, -0.16)  # substep positions -0.16, +0.14: never touches the wall
    assert slow.outcome == "clean_bounce" and slow.final_x < -WALL_HALF
    assert fast.outcome == "crossed" and fast.final_x > WALL_HALF

"""The robot benchmark's harness: crashes become rows, and each injected fault changes the
physics as its label says (so that recall numbers measure the detectors, not the injector)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from bench.robot_faults import RobotFaultInjector, deepest_contact  # noqa: E402
from bench.robots_bench import crash_probe, physical_signs  # noqa: E402
from detectors import GuardConfig, PhysicsGuard, Profile  # noqa: E402

MODEL = "Ant-v5"  # cheap, a free root on a floor, hinge legs: every fault kind applies


def _guarded(seed: int = 0) -> tuple[PhysicsGuard, RobotFaultInjector, np.random.Generator]:
    env = PhysicsGuard(gym.make(MODEL), GuardConfig(profile=Profile(model=MODEL)))
    inj = RobotFaultInjector(env)  # after the guard, as the bench installs it
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(5):
        env.step(rng.uniform(env.action_space.low, env.action_space.high))
    return env, inj, rng


def _fault_step(kind: str, seed: int = 0) -> tuple[PhysicsGuard, RobotFaultInjector,
                                                    dict[str, float]]:
    env, inj, rng = _guarded(seed)
    d = env.unwrapped.data
    before = {"time": float(d.time),
              "warnings": float(d.warning.number.sum())}
    inj.arm(kind, np.random.default_rng([seed, 1]))
    env.step(rng.uniform(env.action_space.low, env.action_space.high))
    return env, inj, before


def test_a_crashing_child_is_a_row_not_the_end() -> None:
    row = crash_probe(Path(__import__("tempfile").mkdtemp()))
    assert row["returncode"] != 0
    assert row["exit"] == "signal SIGABRT"
    assert any("dying" in line for line in row["stderr_tail"])


def test_unarmed_injector_keeps_trajectories_bit_identical() -> None:
    raw = gym.make(MODEL)
    env, _, _ = _guarded(3)
    raw.reset(seed=3)
    rng = np.random.default_rng(3)
    for _ in range(5):
        raw.step(rng.uniform(raw.action_space.low, raw.action_space.high))
    for _ in range(30):
        a = rng.uniform(raw.action_space.low, raw.action_space.high)
        o1 = raw.step(a)[0]
        o2 = env.step(a)[0]
        assert o1.tobytes() == o2.tobytes()
    assert env.unwrapped.data.qpos.tobytes() == raw.unwrapped.data.qpos.tobytes()
    assert env.unwrapped.data.qvel.tobytes() == raw.unwrapped.data.qvel.tobytes()


def test_teleport_floor_sinks_the_robot_into_the_floor() -> None:
    env, inj, _ = _fault_step("teleport_floor")
    assert inj.last is not None
    details = inj.last.details
    lo, hi = details["depth_range_m"]
    assert (lo, hi) == (0.15, 0.6) and lo <= details["depth_m"] <= hi
    # The contact solver pushes back over the remaining substeps, but not all the way.
    assert deepest_contact(inj.scales, env.unwrapped.model, env.unwrapped.data)["depth_m"] > 0.05


def test_teleport_body_makes_a_deep_contact() -> None:
    _, inj, _ = _fault_step("teleport_body", seed=1)
    assert inj.last is not None
    details = inj.last.details
    assert details["injected"] and details["ratio"] >= 1.0  # at least the pair size deep
    assert details["deepest_end"]["depth_m"] > 0.0


def test_kick_adds_the_intended_kinetic_energy() -> None:
    _, inj, _ = _fault_step("kick", seed=2)
    assert inj.last is not None
    d = inj.last.details
    sc = inj.scales
    assert d["target_gain_j"] == pytest.approx(
        20.0 * sc.moving_mass * float(np.linalg.norm(gym.make(MODEL).unwrapped.model.opt.gravity))
        * sc.robot_size)
    assert d["energy_after_j"] - d["energy_before_j"] == pytest.approx(d["target_gain_j"],
                                                                       rel=1e-6)


def test_nan_faults_reach_mujoco() -> None:
    env, _, before = _fault_step("nan_ctrl", seed=4)
    d = env.unwrapped.data
    assert d.warning[int(mujoco.mjtWarning.mjWARN_BADCTRL)].number > 0
    env, _, before = _fault_step("nan_state", seed=5)
    d = env.unwrapped.data
    signs = physical_signs(d, np.zeros_like(d.warning.number), before["time"],
                           env.unwrapped.frame_skip * env.unwrapped.model.opt.timestep,
                           env.unwrapped.model.opt.timestep)
    assert "time" in signs or "warning" in signs  # MuJoCo reset the state inside the step


def test_physical_signs_of_a_clean_step_are_empty() -> None:
    env, _, _ = _guarded(6)
    d = env.unwrapped.data
    w, t = d.warning.number.copy(), float(d.time)
    env.step(np.zeros(env.action_space.shape))
    h = env.unwrapped.model.opt.timestep
    assert physical_signs(d, w, t, env.unwrapped.frame_skip * h, h) == []


@pytest.mark.slow
def test_quick_mode_on_two_models(tmp_path: Path) -> None:
    from bench.robots_bench import corpus

    names = corpus()[0]
    models = [n for n in ("dmc/hopper", "scene/free_joint_motors") if n in names] \
        or names[:2]
    out = tmp_path / "r.json"
    done = subprocess.run([sys.executable, "-m", "bench.robots_bench", "--quick", "--jobs", "2",
                           "--models", ",".join(models[:2]), "--json", str(out)], cwd=ROOT,
                          capture_output=True, text=True, timeout=900, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads(out.read_text())
    assert [r["model"] for r in result["models"]] == models[:2]
    assert result["detectors"]["sha256"]
    assert {a["target"] for a in result["acceptance"]} >= {"no crash", "fault recall >= 99%"}
    assert "fault recall" in done.stdout

"""The guard on model features the gymnasium locomotion envs do not have: free-joint motors,
site thrusters, meshes and height fields, and thin walls hit by accelerating or large bodies.
Real MuJoCo physics throughout; the ground truth comes from where the bodies went."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

from bench.robots import make_env
from detectors import PhysicsGuard
from detectors.kinematics import KinematicsConfig, kinematics
from tests.detectors.helpers import inject_mid_step, make_snapshot

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("scene", ["scene/free_joint_motors", "scene/site_thrusters"])
def test_full_force_random_pushes_gain_no_energy_from_nowhere(scene: str) -> None:
    """10,000 steps of bang-bang controls at the actuators' limits: every joule the motors
    put in is their own work, metered substep by substep, whatever the transmission."""
    env = PhysicsGuard(make_env(scene, max_episode_steps=500))
    assert env.meter.installed, env.meter.reason
    rng = np.random.default_rng(9)
    low, high = env.action_space.low, env.action_space.high
    env.reset(seed=9)
    energy_flags, fastest = [], 0.0
    for _ in range(10_000):
        action = np.where(rng.random(low.shape) < 0.5, low, high)
        _, _, terminated, truncated, info = env.step(action)
        energy_flags += [v.message for v in info["violations"] if v.detector == "energy"]
        fastest = max(fastest, float(np.abs(env.unwrapped.data.qvel[:3]).max()))
        if terminated or truncated:
            env.reset(seed=int(rng.integers(2**31)))
    assert fastest > 1.0, "the pushes should move the body fast"
    assert energy_flags == []


def test_kinematics_names_a_teleport_the_solver_undoes_within_the_step() -> None:
    """Ant's root lowered 0.15-0.6 m after the first of five substeps: the contact solver
    pushes it most of the way back before the step ends, but no velocity moved it."""
    env = PhysicsGuard(gym.make("Ant-v5"))
    rng = np.random.default_rng(4)
    same_step = 0
    for trial in range(20):
        env.reset(seed=trial)
        for _ in range(int(rng.integers(3, 30))):
            env.step(rng.uniform(-1, 1, 8).astype(np.float32))
        depth = float(rng.uniform(0.15, 0.6))
        inject_mid_step(env, lambda m, d, dz=depth: d.qpos.__setitem__(2, d.qpos[2] - dz), 1)
        _, _, _, _, info = env.step(rng.uniform(-1, 1, 8).astype(np.float32))
        names = [v.detector for v in info["violations"]]
        same_step += bool(names) and names[0] == "kinematics"
    assert same_step == 20


def test_kinematics_flags_only_displacement_beyond_tolerance_and_integrator_slack() -> None:
    layout_snapshot = make_snapshot(displacement_error=[0.0, 0.0])
    cut = layout_snapshot.layout
    cfg = KinematicsConfig(True, slice(cut[11], cut[12]), slice(cut[12], cut[13]),
                           np.array([1e-3, 1e-3]), ("slide x", "hinge knee"))
    clean = make_snapshot(displacement_error=[5e-4, -2e-3], displacement_slack=[0.0, 1e-3])
    assert kinematics(None, clean, None, cfg) == []
    jumped = make_snapshot(displacement_error=[-0.2, 0.0])
    (v,) = kinematics(None, jumped, None, cfg)
    assert v.detector == "kinematics" and v.evidence["coordinate"] == "slide x"
    assert np.isclose(v.severity, 200.0) and v.evidence["unexplained"] == -0.2
    off = KinematicsConfig(False, cfg.error, cfg.slack, cfg.tol, cfg.labels)
    assert kinematics(None, jumped, None, off) == []


def test_meshes_height_fields_sdf_and_flex_never_end_the_process() -> None:
    """MuJoCo's ray functions abort the process on a geom type they do not handle; the
    guard runs on every corpus scene with those types, bodies driven into them, in a child
    process so that an abort is a failure here, not a dead test run."""
    code = textwrap.dedent("""
        import numpy as np
        from bench.robots import make_env
        from detectors import PhysicsGuard
        for name in ("scene/mesh_walls", "scene/hfield_terrain", "scene/sdf_drop",
                     "scene/flex"):
            env = PhysicsGuard(make_env(name, max_episode_steps=300))
            rng = np.random.default_rng(3)
            env.reset(seed=3)
            low, high = env.action_space.low, env.action_space.high
            for _ in range(1500):
                _, _, te, tr, _ = env.step(np.where(rng.random(low.shape) < 0.5, low, high))
                if te or tr:
                    env.reset(seed=int(rng.integers(2**31)))
            print(name, "ok")
    """)
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.count(" ok") == 4


WALL_XML = """
<mujoco>
  <option timestep="{dt}" gravity="0 0 0" integrator="Euler"/>
  <worldbody>
    <geom name="wall" type="box" size="{half} 0.5 0.5" pos="{wall_x} 0 0"/>
    <body name="ball">
      <joint name="x" type="slide" axis="1 0 0"/>
      <geom name="ball" type="sphere" size="{radius}" mass="0.05"/>
    </body>
  </worldbody>
  <actuator><motor joint="x" gear="{force}" ctrlrange="0 1"/></actuator>
</mujoco>
"""


class PushedBallEnv(MujocoEnv):
    """A ball on a slide joint, pushed towards a thin wall by a motor (or shot at it)."""

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"]}  # noqa: RUF012

    def __init__(self, path: str, frame_skip: int, speed: float) -> None:
        self.speed = speed
        super().__init__(path, frame_skip, observation_space=gym.spaces.Box(
            -np.inf, np.inf, (2,), np.float64))

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        self.do_simulation(action, self.frame_skip)
        return self._get_obs(), 0.0, False, False, {}

    def reset_model(self) -> Any:
        self.set_state(self.init_qpos, np.array([self.speed]))
        return self._get_obs()

    def _get_obs(self) -> Any:
        return np.concatenate([self.data.qpos, self.data.qvel])


WALL_X = 0.3


def _wall_run(tmp_path: Path, *, force: float, speed: float, frame_skip: int,
              dt: float = 0.002, half: float = 0.005, radius: float = 0.02,
              steps: int = 150) -> tuple[int | None, list[int], float]:
    """(first step whose end has the ball's centre past the wall's near face by half the
    wall's half-thickness, steps flagged by tunnelling, farthest centre)."""
    path = tmp_path / f"wall_{force}_{speed}_{frame_skip}_{half}_{radius}.xml"
    path.write_text(WALL_XML.format(dt=dt, half=half, wall_x=WALL_X, radius=radius,
                                    force=force))
    env = PhysicsGuard(PushedBallEnv(str(path), frame_skip, speed))
    assert env.meter.installed, env.meter.reason
    env.reset(seed=0)
    near = WALL_X - half
    truth, flagged, farthest = None, [], 0.0
    for step in range(steps):
        _, _, _, _, info = env.step(np.ones(1))
        x = float(env.unwrapped.data.qpos[0])
        farthest = max(farthest, x)
        if truth is None and x >= near + 0.5 * half:
            truth = step
        if any(v.detector == "tunnelling" for v in info["violations"]):
            flagged.append(step)
    return truth, flagged, farthest


@pytest.mark.parametrize("frame_skip", [1, 2])
@pytest.mark.parametrize("force", [60.0, 150.0, 400.0, 2000.0])
def test_an_accelerating_ball_is_flagged_in_the_step_it_crosses(
        tmp_path: Path, force: float, frame_skip: int) -> None:
    """Pushed from rest: the ball speeds up all the way into the wall, so the move between
    the kinematics mj_step leaves lags the true one; the end-of-step poses decide."""
    truth, flagged, farthest = _wall_run(tmp_path, force=force, speed=0.0,
                                         frame_skip=frame_skip)
    assert truth is not None and farthest > WALL_X, "the push should drive the ball in"
    assert flagged and flagged[0] == truth, (truth, flagged)


@pytest.mark.parametrize("frame_skip", [1, 2])
@pytest.mark.parametrize("speed", [0.5, 1.0, 2.0])
def test_a_clean_bounce_is_not_flagged(tmp_path: Path, speed: float, frame_skip: int) -> None:
    truth, flagged, farthest = _wall_run(tmp_path, force=0.0, speed=speed,
                                         frame_skip=frame_skip)
    assert farthest < WALL_X - 0.005, "the ball should bounce off the near face"
    assert truth is None and flagged == []


def test_a_large_sphere_moving_less_than_wall_plus_radius_per_step(tmp_path: Path) -> None:
    """A 3 cm sphere at 6 m/s, 2.4 cm per env step (h 2 ms, frame_skip 2), through a 0.8 cm
    wall: each step moves it less than the wall's thickness plus its own radius."""
    truth, flagged, farthest = _wall_run(tmp_path, force=0.0, speed=6.0, frame_skip=2,
                                         half=0.004, radius=0.03)
    assert farthest > WALL_X + 0.004, "the soft contact should let this sphere through"
    assert truth is not None and flagged and flagged[0] == truth, (truth, flagged)


def test_messages_name_the_body_the_type_and_the_index() -> None:
    env = PhysicsGuard(make_env("scene/position_servos"))
    labels = env.facts.geom_labels
    model = env.unwrapped.model
    unnamed = [g for g in range(model.ngeom) if not model.geom(g).name]
    for g in range(model.ngeom):
        body = model.body(model.geom_bodyid[g]).name
        kind = mujoco.mjtGeom(int(model.geom_type[g])).name.removeprefix("mjGEOM_").lower()
        assert f'body "{body}"' in labels[g] and kind in labels[g] and f"#{g}" in labels[g]
    assert all(labels[g].startswith(f"geom #{g} ") for g in unnamed)

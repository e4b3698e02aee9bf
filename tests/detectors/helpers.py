"""Shared test helpers: a thin-wall MuJoCo scene, in-step fault injection, synthetic snapshots."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from detectors.snapshot import Snapshot, snapshot_layout

WALL_XML = """
<mujoco>
  <option timestep="{dt}" gravity="0 0 0" integrator="{integrator}"/>
  <worldbody>
    <geom name="wall" type="box" size="0.005 0.5 0.5" pos="0.3 0 0"/>
    <body name="ball" pos="0 0 0">
      <freejoint/>
      <geom name="ball" type="sphere" size="0.02" mass="0.05"/>
    </body>
  </worldbody>
</mujoco>
"""


class BallWallEnv(gym.Env):
    """A 2 cm ball shot along +x at a 1 cm wall; real MuJoCo physics, no actuators."""

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(self, speed: float, dt: float = 0.002, integrator: str = "Euler",
                 frame_skip: int = 1) -> None:
        self.model = mujoco.MjModel.from_xml_string(WALL_XML.format(dt=dt, integrator=integrator))
        self.data = mujoco.MjData(self.model)
        self.frame_skip = frame_skip
        self.speed = speed
        self.action_space = gym.spaces.Box(-1.0, 1.0, (0,), np.float64)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (6,), np.float64)

    def _obs(self) -> np.ndarray:
        return np.concatenate([self.data.qpos[:3], self.data.qvel[:3]])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        mujoco.mj_resetData(self.model, self.data)
        self.data.qvel[0] = self.speed
        mujoco.mj_forward(self.model, self.data)
        return self._obs(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)
        return self._obs(), 0.0, False, False, {}

    @property
    def ball_x(self) -> float:
        return float(self.data.qpos[0])


def inject_mid_step(env: gym.Env, fault: Callable[[Any, Any], None], substep: int = 1) -> None:
    """Make the next env.step apply `fault(model, data)` after `substep` physics substeps."""
    base = env.unwrapped
    original = base._step_mujoco_simulation

    def faulty(ctrl: Any, n_frames: int) -> None:
        # Through the stepper installed before (the guard's substep meter), in two parts.
        base._step_mujoco_simulation = original
        original(ctrl, substep)
        fault(base.model, base.data)
        original(base.data.ctrl.copy(), n_frames - substep)

    base._step_mujoco_simulation = faulty


def make_snapshot(frame: int = 1, time: float = 0.01, qpos: Any = (0.0,), qvel: Any = (0.0,),
                  ctrl: Any = (), length: Any = (), force: Any = (), energy: float = 0.0,
                  body_pos: Any = ((0.0, 0.0, 0.0),), geom_pos: Any = (),
                  contact_depth: Any = (),
                  contact_geom: Any = (), after_reset: bool = False,
                  warnings: Any = (0,) * 8, work: float = float("nan"),
                  displacement_error: Any = (), displacement_slack: Any = ()) -> Snapshot:
    """A Snapshot built from plain values, for detector tests without MuJoCo."""
    qpos, qvel = np.asarray(qpos, float), np.asarray(qvel, float)
    length, force = np.asarray(length, float), np.asarray(force, float)
    nu = max(len(ctrl), len(length), len(force))
    ctrl = np.asarray(ctrl, float) if len(ctrl) else np.zeros(nu)
    length = length if len(length) else np.zeros(nu)
    force = force if len(force) else np.zeros(nu)
    body_pos = np.asarray(body_pos, float).reshape(-1, 3)
    geom_pos = np.asarray(geom_pos, float).reshape(-1, 3)
    geom_mat = np.tile(np.eye(3).ravel(), (len(geom_pos), 1))
    error = np.asarray(displacement_error, float)
    slack = np.asarray(displacement_slack, float) if len(displacement_slack) else np.zeros(
        len(error))
    layout = snapshot_layout(len(qpos), len(qvel), 0, nu, len(body_pos), len(geom_pos),
                             len(error))
    flat = np.concatenate([qpos, qvel, ctrl, length, force, [energy, 0.0], body_pos.ravel(),
                           geom_pos.ravel(), geom_mat.ravel(), np.zeros(len(qvel)), [work, 0.0],
                           error, slack])
    depth = np.asarray(contact_depth, float)
    geom = np.asarray(contact_geom, np.int32).reshape(-1, 2)
    return Snapshot(frame, time, energy, flat, layout, float(depth.max()) if depth.size else 0.0,
                    depth, geom, np.zeros(len(depth), np.int32),
                    np.asarray(warnings, np.int32).tobytes(), after_reset)

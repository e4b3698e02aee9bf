"""Glitches the physics makes by itself: thin-wall tunnelling and large-timestep blow-ups.

Ground truth comes from the simulation, never from the detectors: for the thin wall, where the
sphere's centre went (tracked substep by substep); for blow-ups, simulated time not advancing
by frame_skip * timestep (MuJoCo's silent auto-reset) or a state that is NaN or beyond MuJoCo's
own "bad" bound of 1e10.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
from numpy.typing import NDArray

from detectors import GuardConfig, PhysicsGuard

SPHERE_RADIUS = 0.01  # a 2 cm sphere ...
WALL_HALF = 0.005  # ... against a 1 cm wall (physics-notes.md)
ENV_STEP_S = 0.02
MUJOCO_BAD = 1e10  # mju_isBad: what MuJoCo itself treats as a diverged value
INTEGRATORS: dict[str, int] = {
    "Euler": int(mujoco.mjtIntegrator.mjINT_EULER),
    "implicitfast": int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST),
}

THIN_WALL_XML = """
<mujoco model="thin_wall">
  <option timestep="{timestep}" integrator="{integrator}" gravity="0 0 0"/>
  <worldbody>
    <geom name="wall" type="box" size="{wall} 0.5 0.5" pos="0 0 0"/>
    <body name="ball" pos="-0.2 0 0">
      <freejoint name="ball"/>
      <geom name="ball" type="sphere" size="{radius}" density="1000"/>
    </body>
  </worldbody>
</mujoco>
"""


class ThinWallEnv(MujocoEnv):
    """A free 2 cm sphere, gravity off, shot along +x at a 1 cm box wall centred at x = 0.

    The substep loop is the one gymnasium's MujocoEnv runs, split into single substeps so that
    the ground truth sees every substep, not only the env steps the guard sees.
    """

    metadata = {"render_modes": []}  # noqa: RUF012 (gymnasium's class attribute)

    def __init__(self, timestep: float, integrator: str) -> None:
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator {integrator!r} not in {list(INTEGRATORS)}")
        frame_skip = round(ENV_STEP_S / timestep)
        if frame_skip < 1 or abs(frame_skip * timestep - ENV_STEP_S) > 1e-12:
            raise ValueError(f"timestep {timestep} must divide the env step {ENV_STEP_S}")
        xml = THIN_WALL_XML.format(timestep=timestep, integrator=integrator, wall=WALL_HALF,
                                   radius=SPHERE_RADIUS)
        fd, path = tempfile.mkstemp(suffix=".xml", prefix="thin_wall_")
        try:
            with os.fdopen(fd, "w") as f:
                f.write(xml)
            obs_space = gym.spaces.Box(-np.inf, np.inf, shape=(13,), dtype=np.float64)
            super().__init__(path, frame_skip, obs_space)
        finally:
            os.unlink(path)
        self.start_x, self.speed = -0.1, 1.0
        self.max_x = -np.inf  # furthest centre x over all substeps since reset

    def configure(self, start_x: float, speed: float) -> None:
        self.start_x, self.speed = start_x, speed

    def _get_obs(self) -> NDArray[np.float64]:
        return np.concatenate([self.data.qpos, self.data.qvel])

    def reset_model(self) -> NDArray[np.float64]:
        qpos, qvel = self.init_qpos.copy(), np.zeros(self.model.nv)
        qpos[:3] = (self.start_x, 0.0, 0.0)
        qvel[0] = self.speed
        self.set_state(qpos, qvel)
        self.max_x = self.start_x
        return self._get_obs()

    def _step_mujoco_simulation(self, ctrl: NDArray[np.float64], n_frames: int) -> None:
        self.data.ctrl[:] = ctrl
        for _ in range(n_frames):
            mujoco.mj_step(self.model, self.data)
            self.max_x = max(self.max_x, float(self.data.qpos[0]))
        mujoco.mj_rnePostConstraint(self.model, self.data)

    def step(self, action: Any) -> tuple[NDArray[np.float64], float, bool, bool, dict[str, Any]]:
        self.do_simulation(np.zeros(0), self.frame_skip)
        return self._get_obs(), 0.0, False, False, {}


@dataclass
class WallShot:
    timestep: float
    integrator: str
    speed: float
    start_x: float
    outcome: str  # crossed | stuck | deep_bounce | clean_bounce
    entry_step: int  # first env step ending with the centre at or past the near face; -1: none
    steps: int
    max_x: float
    final_x: float
    flagged: dict[int, list[str]] = field(default_factory=dict)  # step -> detectors, in order
    first: dict[str, Any] | None = None  # violations[0] of the first flagged step


def shoot(env: PhysicsGuard, speed: float, start_x: float) -> WallShot:
    """One shot: run until the sphere is well clear of the wall, label it from its path."""
    base: ThinWallEnv = env.unwrapped  # type: ignore[assignment]
    base.configure(start_x, speed)
    env.reset(seed=0)  # the scene has no randomness; the seed only satisfies gymnasium
    n = min(400, int(np.ceil(((abs(start_x) + 0.15) / speed + 0.05) / ENV_STEP_S)))
    entry, flagged, first = -1, {}, None
    for i in range(n):
        _, _, _, _, info = env.step(np.zeros(0))
        x = float(base.data.qpos[0])
        if entry < 0 and x >= -WALL_HALF:
            entry = i
        if info["violations"]:
            flagged[i] = [v.detector for v in info["violations"]]
            first = first or info["violations"][0].to_dict()
    final = float(base.data.qpos[0])
    if final > WALL_HALF:
        outcome = "crossed"
    elif final >= -WALL_HALF:
        outcome = "stuck"
    else:
        outcome = "deep_bounce" if base.max_x >= -WALL_HALF else "clean_bounce"
    return WallShot(base.model.opt.timestep, _integrator_name(base), speed, start_x, outcome,
                    entry, n, base.max_x, final, flagged, first)


def _integrator_name(env: ThinWallEnv) -> str:
    code = int(env.model.opt.integrator)
    return next(k for k, v in INTEGRATORS.items() if v == code)


def thin_wall_suite(speeds: list[float], timesteps: list[float], integrators: list[str],
                    shots_per_speed: int, rng: np.random.Generator) -> list[WallShot]:
    shots = []
    for h in timesteps:
        for integ in integrators:
            env = PhysicsGuard(ThinWallEnv(h, integ))
            for v in speeds:
                for _ in range(shots_per_speed):
                    # A random phase: where the sphere sits at substep boundaries when it
                    # reaches the wall decides whether a fast one touches it at all.
                    gap = 0.02 + float(rng.uniform(0.0, 1.0)) * v * ENV_STEP_S
                    shots.append(shoot(env, v, -(WALL_HALF + SPHERE_RADIUS + gap)))
            env.close()
    return shots


@dataclass
class BlowupRun:
    env_id: str
    factor: float
    steps: int
    glitch_steps: list[int]  # ground truth
    glitch_kind: dict[int, str]
    flagged: dict[int, list[str]]  # step -> detectors, in the guard's order
    examples: list[dict[str, Any]]


def _bad(data: mujoco.MjData) -> bool:
    state = np.concatenate([data.qpos, data.qvel, data.ctrl])
    return not bool(np.all(np.abs(state) < MUJOCO_BAD))


def blowup_run(env_id: str, factor: float, steps: int, seed: list[int],
               config: GuardConfig | None = None) -> BlowupRun:
    """Random actions on `env_id` with the timestep multiplied by `factor`."""
    env = gym.make(env_id)
    base = env.unwrapped
    base.model.opt.timestep *= factor  # before the guard reads the model's facts
    guard = PhysicsGuard(env, config)
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    guard.reset(seed=int(rng.integers(2**31)))
    expect = base.frame_skip * base.model.opt.timestep
    glitches, kinds, flagged, examples = [], {}, {}, []
    t_prev = float(base.data.time)
    for i in range(steps):
        _, _, term, trunc, info = guard.step(rng.uniform(low, high))
        t = float(base.data.time)
        if abs(t - t_prev - expect) > 1e-9:
            kinds[i] = "auto_reset"
        elif _bad(base.data):
            kinds[i] = "bad_state"
        if i in kinds:
            glitches.append(i)
        found = info["violations"]
        if found:
            flagged[i] = [v.detector for v in found]
        # Keep a few of what a reader needs to check: misses and flags off the ground truth.
        if (bool(found) != (i in kinds)) and len(examples) < 6:
            examples.append({"step": i, "glitch": kinds.get(i), "time": t, "time_before": t_prev,
                             "violations": [v.to_dict() for v in found]})
        t_prev = t
        if term or trunc:
            guard.reset(seed=int(rng.integers(2**31)))
            t_prev = float(base.data.time)
    guard.close()
    return BlowupRun(env_id, factor, steps, glitches, kinds, flagged, examples)


def clean_run(env_id: str, zero: bool, steps: int, seed: list[int],
              config: GuardConfig | None = None) -> dict[str, Any]:
    """Random or zero actions on an unmodified env for `steps` env steps, resets included: the
    physics is sound, so every flag is a false positive."""
    env = PhysicsGuard(gym.make(env_id), config)
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    _, info = env.reset(seed=int(rng.integers(2**31)))
    flags: list[dict[str, Any]] = []
    by_detector: dict[str, int] = {}
    resets, flagged, since_reset = 0, 0, 0
    for i in range(steps):
        if info["violations"] and not flags:  # a reset that reported something
            flags.append({"step": i, "reset": True,
                          "violations": [v.to_dict() for v in info["violations"]]})
        action = np.zeros_like(low) if zero else rng.uniform(low, high)
        _, _, term, trunc, info = env.step(action)
        since_reset += 1
        if info["violations"]:
            flagged += 1
            for name in {v.detector for v in info["violations"]}:  # steps, not records
                by_detector[name] = by_detector.get(name, 0) + 1
            if len(flags) < 5:
                flags.append({"step": i, "since_reset": since_reset,
                              "violations": [v.to_dict() for v in info["violations"]]})
        if term or trunc:
            _, info = env.reset(seed=int(rng.integers(2**31)))
            resets, since_reset = resets + 1, 0
    env.close()
    return {"env": env_id, "actions": "zero" if zero else "random", "steps": steps,
            "steps_after_reset": resets + 1,
            "resets": resets, "flagged_steps": flagged, "by_detector": by_detector,
            "examples": flags}

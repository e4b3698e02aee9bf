"""Fault injection inside a physics step, between two substeps of the env's own mj_step.

`FaultInjector` replaces `_step_mujoco_simulation` on one env instance (never on the class):
armed with a fault kind, the next env step runs j substeps, injects, then the remaining
n_frames - j substeps. It never calls `mj_step` itself: it calls the `_step_mujoco_simulation`
that was installed when it was built (gymnasium's, or a wrapper's such as the guard's, which
meters actuator work per substep), so build it AFTER `PhysicsGuard(env)`: the guard then sees
both halves of the split step, and an unarmed injector is exactly the step it replaced.

Magnitudes come from the model's geometry and mass, never from the detectors' thresholds:
- teleport: the robot's root is moved down so that its lowest collidable point ends
  0.15-0.6 m below the floor (a jump a physics engine bug or a bad state restore makes);
- kick: an impulse at the centre of mass of one heavy body (>= 5% of the model's mass, and
  free enough to move: at qpos0, mobility x mass at least 10% of the freest such body's)
  that changes that body's velocity by L / T, L the robot's size at its reference pose, T the
  env step: the body would cross the whole robot in one env step, a blow-up-scale velocity no
  actuator or contact produces. Directed away from the floor, and only ever adding energy. If
  MuJoCo itself diverges within that step (auto-reset, or a state beyond 1e10), the physics
  made it an instability and it is labelled so;
- nan_state: one random element of qpos or qvel becomes NaN;
- nan_ctrl: one random element of the control (the action as MuJoCo sees it) becomes NaN.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from numpy.typing import NDArray

KINDS: tuple[str, ...] = ("teleport", "kick", "nan_state", "nan_ctrl")
EXPECTED: dict[str, str] = {
    "teleport": "penetration", "kick": "energy", "nan_state": "instability",
    "nan_ctrl": "instability",
}
TELEPORT_DEPTH_M: tuple[float, float] = (0.15, 0.6)
HEAVY_BODY_SHARE = 0.05
MOBILE_SHARE = 0.01
FREE_SHARE = 0.1
MUJOCO_BAD = 1e10  # mju_isBad: MuJoCo's own bound for a diverged value
_PLANE, _SPHERE, _CAPSULE, _ELLIPSOID, _CYLINDER, _BOX = 0, 2, 3, 4, 5, 6


def _can_collide(model: mujoco.MjModel, g1: int, g2: int) -> bool:
    ct, ca = model.geom_contype, model.geom_conaffinity
    return bool((ct[g1] & ca[g2]) or (ct[g2] & ca[g1]))


def geom_bottom(model: mujoco.MjModel, data: mujoco.MjData, g: int) -> float:
    """Lowest world z of geom g's surface (exact for primitives, bounding sphere otherwise)."""
    z = float(data.geom_xpos[g, 2])
    rz = data.geom_xmat[g].reshape(3, 3)[2]  # world z of each local axis
    size = model.geom_size[g]
    kind = int(model.geom_type[g])
    if kind == _SPHERE:
        return z - size[0]
    if kind == _CAPSULE:
        return z - abs(rz[2]) * size[1] - size[0]
    if kind == _CYLINDER:
        return z - abs(rz[2]) * size[1] - size[0] * math.sqrt(max(0.0, 1.0 - rz[2] ** 2))
    if kind == _BOX:
        return z - float(np.abs(rz) @ size[:3])
    if kind == _ELLIPSOID:
        return z - float(np.linalg.norm(rz * size[:3]))
    return z - float(model.geom_rbound[g])


@dataclass(frozen=True, eq=False)
class ModelScales:
    """What the faults need to know about one model, derived from the model alone."""

    frame_skip: int
    step_time: float
    robot_size: float  # L: largest side of the bounding box of all non-world geoms at qpos0
    kick_dv: float  # L / step_time, m/s
    heavy_bodies: NDArray[np.int64]
    floor_geom: int  # -1 when the model has no plane in the world body
    root_z: int  # qpos index of the root's vertical coordinate, -1 when none
    floor_geoms: NDArray[np.int64]  # robot geoms that can touch the floor

    @classmethod
    def from_model(cls, model: mujoco.MjModel, frame_skip: int) -> ModelScales:
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        g = np.flatnonzero(model.geom_bodyid != 0)
        rb = model.geom_rbound[g, None]
        extent = (data.geom_xpos[g] + rb).max(axis=0) - (data.geom_xpos[g] - rb).min(axis=0)
        size = float(extent.max())
        step_time = float(model.opt.timestep) * frame_skip
        heavy = np.flatnonzero(model.body_mass >= HEAVY_BODY_SHARE * model.body_mass.sum())
        heavy = heavy[heavy != 0]
        # Freedom = mobility x mass (1 for a free body). A body whose centre of mass sits near
        # its joint axis can only take a kick as an absurd spin (Pusher's shoulder pan link).
        freedom = np.array([_mobility(model, data, int(b))[0].max() * model.body_mass[b]
                            for b in heavy])
        heavy = heavy[freedom >= FREE_SHARE * freedom.max()]
        planes = [i for i in range(model.ngeom)
                  if model.geom_type[i] == _PLANE and model.geom_bodyid[i] == 0]
        floor = planes[0] if planes else -1
        root_z = -1
        for j in range(model.njnt):
            body = int(model.jnt_bodyid[j])
            if model.body_parentid[body] != 0:
                continue
            adr, jtype = int(model.jnt_qposadr[j]), int(model.jnt_type[j])
            if jtype == mujoco.mjtJoint.mjJNT_FREE:
                root_z = adr + 2
            elif jtype == mujoco.mjtJoint.mjJNT_SLIDE and abs(model.jnt_axis[j, 2]) > 0.999:
                root_z = adr
            if root_z >= 0:
                break
        touching = np.array([i for i in g if floor >= 0 and _can_collide(model, i, floor)],
                            dtype=np.int64)
        return cls(frame_skip, step_time, size, size / step_time, heavy, floor, root_z,
                   touching)

    @property
    def can_teleport(self) -> bool:
        return self.floor_geom >= 0 and self.root_z >= 0 and self.floor_geoms.size > 0


def _teleport(model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator,
              sc: ModelScales) -> dict[str, Any]:
    if not sc.can_teleport:
        raise ValueError("teleport needs a floor plane and a free or vertical-slide root joint")
    mujoco.mj_kinematics(model, data)
    floor_z = float(data.geom_xpos[sc.floor_geom, 2])
    lowest = min(geom_bottom(model, data, int(g)) for g in sc.floor_geoms)
    depth = float(rng.uniform(*TELEPORT_DEPTH_M))
    shift = lowest - floor_z + depth
    data.qpos[sc.root_z] -= shift
    return {"depth_m": depth, "shift_m": shift, "qpos_index": sc.root_z}


def _fresh_energy(model: mujoco.MjModel, data: mujoco.MjData, scratch: mujoco.MjData) -> float:
    """Current potential + kinetic energy, computed on a scratch copy (data stays untouched)."""
    scratch.qpos[:], scratch.qvel[:] = data.qpos, data.qvel
    scratch.act[:], scratch.ctrl[:], scratch.time = data.act, data.ctrl, data.time
    flags = model.opt.enableflags
    model.opt.enableflags = flags | int(mujoco.mjtEnableBit.mjENBL_ENERGY)
    mujoco.mj_forward(model, scratch)
    model.opt.enableflags = flags
    return float(scratch.energy.sum())


def _mobility(model: mujoco.MjModel, data: mujoco.MjData, body: int
              ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(eigenvalues, eigenvectors of J M^-1 J^T, M^-1 J^T as rows) for the body's centre of mass:
    its velocity change per unit impulse. Needs mj_fwdPosition's mass matrix and Jacobians."""
    jac = np.zeros((3, model.nv))
    mujoco.mj_jacBodyCom(model, data, jac, None, body)
    minv_jt = np.empty((3, model.nv))
    mujoco.mj_solveM(model, data, minv_jt, jac)  # row i: M^-1 J[i]
    w, v = np.linalg.eigh(jac @ minv_jt.T)
    return w, v, minv_jt


def _kick(model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator,
          sc: ModelScales, scratch: mujoco.MjData, scale: float) -> dict[str, Any]:
    mujoco.mj_fwdPosition(model, data)  # current mass matrix and Jacobians
    body = int(rng.choice(sc.heavy_bodies))
    w, v, minv_jt = _mobility(model, data, body)
    mobility = (v * w) @ v.T
    # Directions the body moves in at least 1% as easily as in its easiest one: a kick along a
    # near-singular direction would spin the joints to absurd rates (an instability, not an
    # energy fault).
    free = v[:, w > MOBILE_SHARE * max(float(w.max()), 1e-300)]
    if free.shape[1] == 0:
        raise ValueError(f"body {body} cannot move: no kick possible")
    qm = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, qm)
    before = _fresh_energy(model, data, scratch)
    for _ in range(32):
        direction = free @ rng.normal(size=free.shape[1])
        direction /= np.linalg.norm(direction)
        if sc.floor_geoms.size and direction[2] < 0.0:
            # Away from the floor: a kick into it is also a collision fault, whose primary
            # finding is rightly penetration. Keeps the fault kinds separable.
            direction = -direction
        dv_body = scale * sc.kick_dv * direction
        dqvel = minv_jt.T @ np.linalg.lstsq(mobility, dv_body, rcond=None)[0]
        gain = float(data.qvel @ qm @ dqvel) + 0.5 * float(dqvel @ qm @ dqvel)
        if gain > 0.0:  # a kick that slows the body down first is not an energy fault
            break
    else:
        raise ValueError(f"no energy-adding kick of {scale * sc.kick_dv:.3g} m/s found")
    data.qvel[:] += dqvel
    after = _fresh_energy(model, data, scratch)
    return {"body": body, "body_name": model.body(body).name, "dv_mps": scale * sc.kick_dv,
            "dv_body": dv_body.tolist(), "kick_ke_j": 0.5 * float(dqvel @ qm @ dqvel),
            "energy_before_j": before, "energy_after_j": after}


def _nan_state(data: mujoco.MjData, rng: np.random.Generator) -> dict[str, Any]:
    part = "qpos" if rng.random() < 0.5 else "qvel"
    arr = data.qpos if part == "qpos" else data.qvel
    index = int(rng.integers(arr.size))
    arr[index] = np.nan
    return {"part": part, "index": index}


def _nan_ctrl(data: mujoco.MjData, rng: np.random.Generator) -> dict[str, Any]:
    index = int(rng.integers(data.ctrl.size))
    data.ctrl[index] = np.nan
    return {"part": "ctrl", "index": index}


@dataclass
class Injection:
    kind: str
    substep: int  # faults happen after this many of the step's substeps
    n_frames: int
    time: float  # simulated time at the injection
    details: dict[str, Any]


class FaultInjector:
    """Owns one MuJoCo env instance's substep loop; inject with `arm(kind)` before `step`.

    Build it after every other wrapper of `_step_mujoco_simulation` (the guard's): it saves
    the one installed at construction and runs the substeps through it, `inner(ctrl, j)`,
    the fault, `inner(data.ctrl.copy(), n_frames - j)`; the current `data.ctrl` is passed on
    so that a NaN-ctrl fault is not overwritten by the action.
    """

    kinds: tuple[str, ...] = KINDS
    expected: dict[str, str] = EXPECTED
    min_frame_skip = 2  # a subclass may inject before the only substep of a frame_skip-1 env

    def __init__(self, env: gym.Env) -> None:
        base = env.unwrapped
        self.model: mujoco.MjModel = base.model
        self.data: mujoco.MjData = base.data
        frame_skip = int(base.frame_skip)
        if frame_skip < self.min_frame_skip:
            raise ValueError(f"faults go between substeps; frame_skip is {frame_skip}, "
                             f"need >= {self.min_frame_skip}")
        self.frame_skip = frame_skip
        self.scales = self._scales(frame_skip)
        self._scratch = mujoco.MjData(self.model)
        self._pending: tuple[str, np.random.Generator, float] | None = None
        self.last: Injection | None = None
        # The step function installed now (gymnasium's bound method, or a wrapper's instance
        # attribute): both halves of a split step go through it.
        self._inner: Callable[[Any, int], None] = base._step_mujoco_simulation
        # An instance attribute shadows the class method for this env only.
        base._step_mujoco_simulation = self._step_mujoco_simulation

    def _scales(self, frame_skip: int) -> Any:
        return ModelScales.from_model(self.model, frame_skip)

    @property
    def step_time(self) -> float:
        return float(self.model.opt.timestep) * self.frame_skip

    def supports(self, kind: str) -> bool:
        return kind != "teleport" or self.scales.can_teleport

    def arm(self, kind: str, rng: np.random.Generator, scale: float = 1.0) -> None:
        """Inject `kind` in the next step; `scale` multiplies the kick's velocity change."""
        if kind not in self.kinds:
            raise ValueError(f"unknown fault kind {kind!r}; known: {list(self.kinds)}")
        if not self.supports(kind):
            raise ValueError(f"fault {kind!r} is not meaningful for this model")
        self._pending = (kind, rng, scale)

    def _inject(self, kind: str, rng: np.random.Generator, scale: float) -> dict[str, Any]:
        """Change MjData between two substeps; returns what was done."""
        m, d = self.model, self.data
        if kind == "teleport":
            return _teleport(m, d, rng, self.scales)
        if kind == "kick":
            return _kick(m, d, rng, self.scales, self._scratch, scale)
        if kind == "nan_state":
            return _nan_state(d, rng)
        return _nan_ctrl(d, rng)

    def _aftermath(self, kind: str, details: dict[str, Any]) -> dict[str, Any]:
        """What is left of the fault when the env step ends, as the guard will see MjData."""
        d, sc = self.data, self.scales
        if kind == "teleport":
            floor = sc.floor_geom
            c = d.contact
            on_floor = (c.geom[:, 0] == floor) | (c.geom[:, 1] == floor)
            depth = (c.includemargin - c.dist)[on_floor]
            return {"depth_end_m": float(depth.max()) if depth.size else 0.0}
        if kind == "kick":
            end = _fresh_energy(self.model, d, self._scratch)
            return {"energy_gain_end_j": end - details["energy_before_j"]}
        return {"time_end": float(d.time), "ctrl_nan_end": bool(np.isnan(d.ctrl).any())}

    def _diverged(self, t_start: float) -> bool:
        """MuJoCo reset the state inside this step, or left it beyond its own bad bound."""
        d = self.data
        if abs(d.time - t_start - self.step_time) > 1e-9:
            return True
        return not bool(np.all(np.abs(np.concatenate([d.qpos, d.qvel])) < MUJOCO_BAD))

    def _step_mujoco_simulation(self, ctrl: NDArray[np.float64], n_frames: int) -> None:
        if self._pending is None:
            self._inner(ctrl, n_frames)
            return
        d = self.data
        kind, rng, scale = self._pending
        self._pending = None
        t_start = float(d.time)
        j = int(rng.integers(1, n_frames)) if n_frames >= 2 else 0
        if j:
            self._inner(ctrl, j)
        else:  # frame_skip 1: the fault comes before the only substep, after the action
            d.ctrl[:] = ctrl
        t = float(d.time)
        details = self._inject(kind, rng, scale)
        # The current ctrl, not the action: a NaN-ctrl fault must reach the remaining substeps.
        self._inner(d.ctrl.copy(), n_frames - j)
        details.update(self._aftermath(kind, details), diverged=self._diverged(t_start))
        self.last = Injection(kind, j, n_frames, t, details)

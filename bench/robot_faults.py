"""Faults for arbitrary robot models (bench/robots_bench.py), injected between two substeps.

`RobotFaultInjector` is bench/faults.py's `FaultInjector` (same substep split, same
composition rule: build it AFTER `PhysicsGuard(env)`, it runs the substeps through the step
function installed before it) with faults sized for models nobody tuned the bench for: every
magnitude comes from the model's geometry and masses, never from the detectors' thresholds.

- teleport_floor: a free body that can touch the floor (the robot's root, or a free object) is
  lowered so that its lowest collidable point ends U(lo, 4 lo) below the floor plane, lo =
  0.15 m for a body at least 0.6 m across (0.15-0.6 m, as on the gymnasium envs), else
  max(0.25 x its size, 3 x its typical foot half-extent): a small robot sinks as deep relative
  to its size as a big one, and always several foot thicknesses. Skipped without a horizontal
  floor plane or a floor-touching free body.
- teleport_body: a movable body is moved so that one of its collision geoms overlaps another
  geom it can collide with by at least their "pair size" (the sum of the two smallest
  half-extents: one is pushed through the other's core; for a plane, twice the geom's own
  half-extent: sunk entirely). Chosen by geometry on a scratch MjData: either one joint set to
  a random value in its range (an arm link swung into the table, a leg into the torso), or a
  free body translated so that one of its geoms is centred inside another body's geom.
- kick: a velocity change of one heavy moving body's centre of mass that adds exactly
  KICK_ENERGY_FACTOR x M g L of kinetic energy, M the moving mass (bodies not welded to the
  world), L the moving geoms' extent at qpos0, g |gravity| (9.81 without gravity): twenty
  times the work of lifting the whole moving robot by its own size within one env step, far
  beyond what its actuators can do. Directed away from the floor (a kick into the floor is a
  collision fault, rightly named penetration). If MuJoCo diverges within the step it is
  labelled an instability (bench/fault_trials.py).
- nan_state, nan_ctrl: as bench/faults.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from numpy.typing import NDArray

from bench.faults import (
    FREE_SHARE,
    HEAVY_BODY_SHARE,
    MOBILE_SHARE,
    FaultInjector,
    _can_collide,
    _fresh_energy,
    _mobility,
    _nan_ctrl,
    _nan_state,
    geom_bottom,
)

ROBOT_KINDS: tuple[str, ...] = ("teleport_floor", "teleport_body", "kick", "nan_state",
                                "nan_ctrl")
ROBOT_EXPECTED: dict[str, str] = {
    "teleport_floor": "penetration", "teleport_body": "penetration", "kick": "energy",
    "nan_state": "instability", "nan_ctrl": "instability",
}
# A teleport is named by what it is, a move no velocity explains (kinematics), or by what it
# causes, an overlap (penetration; tunnelling when a thin geom's centre ended inside another).
ACCEPTED: dict[str, frozenset[str]] = {
    "teleport_floor": frozenset({"kinematics", "penetration", "tunnelling"}),
    "teleport_body": frozenset({"kinematics", "penetration", "tunnelling"}),
    "kick": frozenset({"energy"}),
    "nan_state": frozenset({"instability"}),
    "nan_ctrl": frozenset({"instability"}),
}
BIG_ROBOT_M = 0.6  # at least this across: the gymnasium envs' 0.15-0.6 m teleport
TELEPORT_DEPTH_M = 0.15
SMALL_SIZE_SHARE = 0.25
FOOT_FACTOR = 3.0
DEPTH_SPAN = 4.0  # depth ~ U(lo, DEPTH_SPAN x lo)
KICK_ENERGY_FACTOR = 20.0
TRIES = 64
_PLANE, _HFIELD, _MESH = 0, 1, 7


def _half_extents(model: mujoco.MjModel) -> NDArray[np.float64]:
    """Smallest half-extent of every geom (its local bounding box; inf for planes)."""
    out = model.geom_aabb[:, 3:].min(axis=1).astype(float)
    out[model.geom_type == _PLANE] = np.inf
    return out


def _bottom(model: mujoco.MjModel, data: mujoco.MjData, g: int) -> float:
    """Lowest world z of geom g: exact for primitives and meshes (their vertices)."""
    if int(model.geom_type[g]) == _MESH and model.geom_dataid[g] >= 0:
        mesh = int(model.geom_dataid[g])
        adr, n = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
        verts = model.mesh_vert[adr:adr + n]
        rz = data.geom_xmat[g].reshape(3, 3)[2]
        return float(data.geom_xpos[g, 2] + (verts @ rz).min())
    return geom_bottom(model, data, g)


def _extent(data: mujoco.MjData, model: mujoco.MjModel, geoms: NDArray[np.int64]) -> float:
    if geoms.size == 0:
        return 0.0
    rb = model.geom_rbound[geoms, None]
    box = (data.geom_xpos[geoms] + rb).max(axis=0) - (data.geom_xpos[geoms] - rb).min(axis=0)
    return float(box.max())


@dataclass(frozen=True)
class FloorBody:
    """A free body that can touch the floor, and how deep a teleport sinks it."""

    body: int
    qpos_z: int  # qpos index of its free joint's z
    geoms: tuple[int, ...]  # its subtree's geoms that can collide with the floor
    size_m: float
    foot_half_extent_m: float
    depth_m: tuple[float, float]


@dataclass(frozen=True, eq=False)
class RobotScales:
    """What the faults need to know about one model, derived from the model alone."""

    frame_skip: int
    step_time: float
    robot_size: float  # L: largest side of the moving geoms' bounding box at qpos0
    moving_mass: float  # mass of the bodies not welded to the world
    kick_energy_j: float
    heavy_bodies: NDArray[np.int64]
    floor_geom: int  # a horizontal plane of the world body, -1 when none
    floor_bodies: tuple[FloorBody, ...]
    free_bodies: tuple[tuple[int, int], ...]  # (body, qpos address) of every free joint
    joints: tuple[int, ...]  # hinge and slide joints (teleport_body's swings)
    half_extent: NDArray[np.float64]
    collidable: NDArray[np.bool_]  # geom-by-geom contype/conaffinity filter

    @classmethod
    def from_model(cls, model: mujoco.MjModel, frame_skip: int) -> RobotScales:
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        moving_body = model.body_weldid != 0
        moving_body[0] = False
        moving_geoms = np.flatnonzero(moving_body[model.geom_bodyid])
        size = _extent(data, model, moving_geoms)
        moving_mass = float(model.body_mass[moving_body].sum())
        g = float(np.linalg.norm(model.opt.gravity)) or 9.81
        step_time = float(model.opt.timestep) * frame_skip
        heavy = np.flatnonzero(moving_body & (model.body_mass >= HEAVY_BODY_SHARE * moving_mass))
        if heavy.size:
            # Freedom = mobility x mass: a body whose centre of mass sits on its joint axis can
            # only take a kick as an absurd spin.
            freedom = np.array([_mobility(model, data, int(b))[0].max() * model.body_mass[b]
                                for b in heavy])
            heavy = heavy[freedom >= FREE_SHARE * max(float(freedom.max()), 1e-300)]
        ct, ca = model.geom_contype, model.geom_conaffinity
        collidable = ((ct[:, None] & ca[None, :]) | (ca[:, None] & ct[None, :])) != 0
        floors = [i for i in range(model.ngeom)
                  if model.geom_type[i] == _PLANE and model.geom_bodyid[i] == 0
                  and data.geom_xmat[i].reshape(3, 3)[2, 2] > 0.999]
        floor = floors[0] if floors else -1
        half = _half_extents(model)
        free = []
        for j in range(model.njnt):
            if int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_FREE):
                free.append((int(model.jnt_bodyid[j]), int(model.jnt_qposadr[j])))
        floor_bodies = []
        for body, adr in free:
            subtree = np.flatnonzero(model.body_rootid == body)
            geoms = np.flatnonzero(np.isin(model.geom_bodyid, subtree))
            touching = np.array([i for i in geoms if floor >= 0 and _can_collide(model, i, floor)],
                                dtype=np.int64)
            if touching.size == 0:
                continue
            body_size = _extent(data, model, geoms)
            foot = float(np.median(half[touching]))
            lo = (TELEPORT_DEPTH_M if body_size >= BIG_ROBOT_M
                  else max(SMALL_SIZE_SHARE * body_size, FOOT_FACTOR * foot))
            floor_bodies.append(FloorBody(body, adr + 2, tuple(int(i) for i in touching),
                                          body_size, foot, (lo, DEPTH_SPAN * lo)))
        swing = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        joints = tuple(j for j in range(model.njnt) if int(model.jnt_type[j]) in swing)
        return cls(frame_skip, step_time, size, moving_mass,
                   KICK_ENERGY_FACTOR * moving_mass * g * max(size, 1e-3), heavy, floor,
                   tuple(floor_bodies), tuple(free), joints, half, collidable)


def pair_depth_scale(sc: RobotScales, model: mujoco.MjModel, g1: int, g2: int) -> float:
    """The overlap that counts as deep for a geom pair: the sum of the two smallest
    half-extents (one pushed through the other's core); on a plane or height field twice the
    solid's own (sunk entirely)."""
    if g1 < 0 or g2 < 0:  # a flex contact (geom -1): the geom's own half-extent
        return float(sc.half_extent[max(g1, g2)]) if max(g1, g2) >= 0 else math.inf
    h1, h2 = float(sc.half_extent[g1]), float(sc.half_extent[g2])
    ground = (_PLANE, _HFIELD)
    if int(model.geom_type[g1]) in ground:
        return 2.0 * h2
    if int(model.geom_type[g2]) in ground:
        return 2.0 * h1
    return h1 + h2


def deepest_contact(sc: RobotScales, model: mujoco.MjModel, data: mujoco.MjData
                    ) -> dict[str, Any]:
    """The active contact (exclude == 0) with the largest depth / pair scale, from MjData."""
    c = data.contact
    best: dict[str, Any] = {"ratio": 0.0, "depth_m": 0.0, "geoms": [-1, -1]}
    if data.ncon == 0:
        return best
    active = np.flatnonzero(c.exclude == 0)
    for i in active:
        g1, g2 = int(c.geom[i, 0]), int(c.geom[i, 1])
        depth = float(c.includemargin[i] - c.dist[i])
        ratio = depth / max(pair_depth_scale(sc, model, g1, g2), 1e-9)
        if ratio > best["ratio"]:
            best = {"ratio": ratio, "depth_m": depth, "geoms": [g1, g2],
                    "names": [model.geom(g).name if g >= 0 else "<flex>" for g in (g1, g2)]}
    return best


class RobotFaultInjector(FaultInjector):
    """FaultInjector with ROBOT_KINDS; build it after the guard (see bench/faults.py)."""

    kinds = ROBOT_KINDS
    expected = ROBOT_EXPECTED
    # Corpus models with frame_skip 1 (dm-control's acrobot, cartpole, ...) have no "between
    # substeps": their fault comes after the action is set, before the only substep.
    min_frame_skip = 1

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._probe = mujoco.MjData(self.model)

    def _scales(self, frame_skip: int) -> RobotScales:
        return RobotScales.from_model(self.model, frame_skip)

    def supports(self, kind: str) -> bool:
        sc = self.scales
        if kind == "teleport_floor":
            return bool(sc.floor_bodies)
        if kind == "teleport_body":
            return bool(sc.joints or sc.free_bodies)
        if kind == "kick":
            return sc.heavy_bodies.size > 0
        if kind == "nan_ctrl":
            return self.model.nu > 0
        return kind in self.kinds

    def _inject(self, kind: str, rng: np.random.Generator, scale: float) -> dict[str, Any]:
        m, d = self.model, self.data
        if kind == "teleport_floor":
            return self._teleport_floor(rng)
        if kind == "teleport_body":
            return self._teleport_body(rng)
        if kind == "kick":
            return self._kick(rng, scale)
        if kind == "nan_state":
            return _nan_state(d, rng)
        del m
        return _nan_ctrl(d, rng)

    def _aftermath(self, kind: str, details: dict[str, Any]) -> dict[str, Any]:
        if kind.startswith("teleport"):
            end = deepest_contact(self.scales, self.model, self.data)
            return {"deepest_end": end}
        if kind == "kick":
            end = _fresh_energy(self.model, self.data, self._scratch)
            return {"energy_gain_end_j": end - details["energy_before_j"]}
        return {"time_end": float(self.data.time)}

    def _teleport_floor(self, rng: np.random.Generator) -> dict[str, Any]:
        m, d, sc = self.model, self.data, self.scales
        fb = sc.floor_bodies[int(rng.integers(len(sc.floor_bodies)))]
        mujoco.mj_kinematics(m, d)
        floor_z = float(d.geom_xpos[sc.floor_geom, 2])
        lowest = min(_bottom(m, d, g) for g in fb.geoms)
        depth = float(rng.uniform(*fb.depth_m))
        shift = lowest - floor_z + depth
        d.qpos[fb.qpos_z] -= shift
        return {"injected": True, "body": m.body(fb.body).name, "depth_m": depth,
                "shift_m": shift, "depth_range_m": list(fb.depth_m)}

    def _deep_after(self, qpos: NDArray[np.float64]) -> dict[str, Any]:
        """Deepest contact of the configuration `qpos`, on a scratch MjData."""
        p = self._probe
        p.qpos[:] = qpos
        p.qvel[:] = 0.0
        mujoco.mj_fwdPosition(self.model, p)
        return deepest_contact(self.scales, self.model, p)

    def _swing_joint(self, rng: np.random.Generator, base: NDArray[np.float64]
                     ) -> dict[str, Any] | None:
        m, sc = self.model, self.scales
        for _ in range(TRIES):
            j = sc.joints[int(rng.integers(len(sc.joints)))]
            adr = int(m.jnt_qposadr[j])
            q = base.copy()
            if m.jnt_limited[j]:
                q[adr] = rng.uniform(*m.jnt_range[j])
            elif int(m.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_HINGE):
                q[adr] += rng.uniform(-math.pi, math.pi)
            else:
                q[adr] += rng.uniform(-1.0, 1.0) * sc.robot_size
            deep = self._deep_after(q)
            if deep["ratio"] >= 1.0:
                return {"method": "joint", "joint": m.joint(j).name, "qpos": q, **deep}
        return None

    def _move_free(self, rng: np.random.Generator, base: NDArray[np.float64]
                   ) -> dict[str, Any] | None:
        m, sc, d = self.model, self.scales, self.data
        mujoco.mj_kinematics(m, d)
        for _ in range(TRIES):
            body, adr = sc.free_bodies[int(rng.integers(len(sc.free_bodies)))]
            mine = np.flatnonzero(np.isin(m.geom_bodyid,
                                          np.flatnonzero(m.body_rootid == body)))
            mine = mine[np.isfinite(sc.half_extent[mine])]
            if mine.size == 0:
                continue
            a = int(rng.choice(mine))
            others = np.flatnonzero(sc.collidable[a]
                                    & ~np.isin(np.arange(m.ngeom), mine)
                                    & np.isfinite(sc.half_extent)
                                    & (m.geom_type != _HFIELD))
            if others.size == 0:
                continue
            b = int(rng.choice(others))
            offset = rng.normal(size=3)
            offset *= 0.25 * sc.half_extent[b] / max(float(np.linalg.norm(offset)), 1e-12)
            q = base.copy()
            q[adr:adr + 3] += d.geom_xpos[b] + offset - d.geom_xpos[a]
            deep = self._deep_after(q)
            if deep["ratio"] >= 1.0:
                return {"method": "free", "body": m.body(body).name, "qpos": q, **deep}
        return None

    def _chain_dofs(self, body: int) -> NDArray[np.int64]:
        """The dofs that move `body`: its joints and its ancestors', but not the root's free
        joint (a limb is swung into something, the whole robot is not carried there), unless
        the body is the free body itself."""
        m = self.model
        dofs: list[int] = []
        b = body
        while b != 0:
            for j in range(int(m.body_jntadr[b]), int(m.body_jntadr[b] + m.body_jntnum[b])):
                adr = int(m.jnt_dofadr[j])
                if int(m.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_FREE):
                    if b == body:
                        dofs += [adr, adr + 1, adr + 2]
                    continue
                n = {int(mujoco.mjtJoint.mjJNT_BALL): 3}.get(int(m.jnt_type[j]), 1)
                dofs += list(range(adr, adr + n))
            b = int(m.body_parentid[b])
        return np.array(sorted(dofs), dtype=np.int64)

    def _reach(self, rng: np.random.Generator, base: NDArray[np.float64]
               ) -> dict[str, Any] | None:
        """Move a movable geom's centre into another geom it can collide with (another body's
        solid: its centre; a plane: twice the geom's half-extent below it) by damped
        least-squares inverse kinematics over the joints that move it, within joint ranges."""
        m, sc, p = self.model, self.scales, self._probe
        movable = np.flatnonzero((m.body_weldid[m.geom_bodyid] != 0)
                                 & np.isfinite(sc.half_extent) & sc.collidable.any(axis=1))
        if movable.size == 0:
            return None
        jacp = np.zeros((3, m.nv))
        limited = [j for j in sc.joints if m.jnt_limited[j]]
        for _ in range(TRIES // 4):
            a = int(rng.choice(movable))
            body = int(m.geom_bodyid[a])
            dofs = self._chain_dofs(body)
            partners = np.flatnonzero(sc.collidable[a] & (m.geom_bodyid != body)
                                      & (m.geom_type != _HFIELD))
            if dofs.size == 0 or partners.size == 0:
                continue
            solids = partners[np.isfinite(sc.half_extent[partners])]
            pick = solids if solids.size and (rng.random() < 0.5 or solids.size == partners.size)\
                else partners
            b = int(rng.choice(pick))
            p.qpos[:] = base
            for _ in range(30):
                mujoco.mj_kinematics(m, p)
                mujoco.mj_comPos(m, p)
                if np.isfinite(sc.half_extent[b]):
                    target = p.geom_xpos[b].copy()
                else:  # a plane: below it, under the geom
                    normal = p.geom_xmat[b].reshape(3, 3)[:, 2]
                    height = float((p.geom_xpos[a] - p.geom_xpos[b]) @ normal)
                    target = p.geom_xpos[a] - (height + 2.0 * sc.half_extent[a]) * normal
                err = target - p.geom_xpos[a]
                if float(np.linalg.norm(err)) < 0.1 * sc.half_extent[a]:
                    break
                mujoco.mj_jac(m, p, jacp, None, p.geom_xpos[a], body)
                jac = jacp[:, dofs]
                step = jac.T @ np.linalg.solve(jac @ jac.T + 1e-4 * np.eye(3), err)
                dq = np.zeros(m.nv)
                dq[dofs] = step
                q = p.qpos.copy()
                mujoco.mj_integratePos(m, q, dq, 1.0)
                for j in limited:
                    adr = int(m.jnt_qposadr[j])
                    q[adr] = np.clip(q[adr], *m.jnt_range[j])
                p.qpos[:] = q
            q = p.qpos.copy()
            deep = self._deep_after(q)
            if deep["ratio"] >= 1.0:
                return {"method": "reach", "geom": m.geom(a).name, "into": m.geom(b).name,
                        "qpos": q, **deep}
        return None

    def _teleport_body(self, rng: np.random.Generator) -> dict[str, Any]:
        sc, d = self.scales, self.data
        base = d.qpos.copy()
        methods = [self._reach]
        methods += [f for f, ok in ((self._swing_joint, bool(sc.joints)),
                                    (self._move_free, bool(sc.free_bodies))) if ok]
        for method in methods:
            found = method(rng, base)
            if found is not None:
                d.qpos[:] = found.pop("qpos")
                return {"injected": True, **found}
        return {"injected": False}

    def _kick(self, rng: np.random.Generator, scale: float) -> dict[str, Any]:
        m, d, sc = self.model, self.data, self.scales
        mujoco.mj_fwdPosition(m, d)  # current mass matrix and Jacobians
        body = int(rng.choice(sc.heavy_bodies))
        w, v, minv_jt = _mobility(m, d, body)
        mobility = (v * w) @ v.T
        free = v[:, w > MOBILE_SHARE * max(float(w.max()), 1e-300)]
        qm = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, qm)
        before = _fresh_energy(m, d, self._scratch)
        direction = free @ rng.normal(size=free.shape[1])
        direction /= np.linalg.norm(direction)
        if sc.floor_geom >= 0 and direction[2] < 0.0:
            direction = -direction  # away from the floor: a kick into it is a collision
        unit = minv_jt.T @ np.linalg.lstsq(mobility, direction, rcond=None)[0]
        # Added kinetic energy of dq = s * unit: s (qvel M unit) + s^2 (unit M unit) / 2.
        k, c = float(unit @ qm @ unit), float(d.qvel @ qm @ unit)
        target = scale * sc.kick_energy_j
        s = (-c + math.sqrt(c * c + 2.0 * k * target)) / k
        dq = s * unit
        d.qvel[:] += dq
        after = _fresh_energy(m, d, self._scratch)
        return {"body": body, "body_name": m.body(body).name, "dv_mps": s,
                "target_gain_j": target, "kick_ke_j": 0.5 * float(dq @ qm @ dq),
                "energy_before_j": before, "energy_after_j": after}

"""The MuJoCo adapter: the only module that reads MjModel/MjData.

`ModelFacts` are the constants the detectors need, derived once per model. `SnapshotReader`
turns the live MjData into an immutable `Snapshot` per env step with a handful of numpy calls
(array views into MjData are cached once, since MjData never reallocates them). `MujocoRays`
answers the one geometry query a detector needs, behind a small protocol.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray

# Indices into MjData.warning (mjtWarning).
WARN_NAMES: tuple[str, ...] = (
    "INERTIA", "CONTACTFULL", "CNSTRFULL", "BADQPOS", "BADQVEL", "BADQACC", "BADCTRL",
)
BAD_STATE_WARNINGS: tuple[int, ...] = (1, 2, 3, 4, 5, 6)

_PLANE, _HFIELD, _SPHERE, _CAPSULE, _ELLIPSOID, _CYLINDER, _BOX = 0, 1, 2, 3, 4, 5, 6


def _read_only(view: NDArray[np.float64]) -> NDArray[np.float64]:
    view.flags.writeable = False
    return view


class Snapshot(NamedTuple):
    """Physics state after one env step (or a reset). Immutable: a tuple over private copies.

    One copy of MjData's vectors (`flat`, cut by `layout` into qpos | qvel | act | ctrl |
    actuator_length | actuator_force | energy (potential, kinetic) | body positions | geom
    positions | geom orientations) keeps the read to a few numpy calls. The positions are
    MjData's kinematics as mj_step leaves them, i.e. at the start of the last substep. The
    named parts are read-only views; the detectors read `flat`
    directly (never writing it), since a writeable flag costs as much as a detector check.
    `energy` is MuJoCo's potential + kinetic energy (detectors/energy.py says for which
    instant), and the actuator values describe the same instant. `contact_depth` is the
    penetration beyond the pair's margin (positive = overlapping) of the contacts deeper than
    the reader's `contact_floor`, with their geoms and MuJoCo's exclude flag (0 = active);
    `max_depth` is the deepest of all contacts (0 without contacts). `warnings` are MjData's
    warning counters as raw bytes, so that comparing two snapshots is one bytes comparison.
    """

    frame: int
    time: float
    energy: float
    flat: NDArray[np.float64]
    layout: tuple[int, ...]
    max_depth: float
    contact_depth: NDArray[np.float64]
    contact_geom: NDArray[np.int32]
    contact_exclude: NDArray[np.int32]
    warnings: bytes
    after_reset: bool

    @property
    def qpos(self) -> NDArray[np.float64]:
        return _read_only(self.flat[: self.layout[0]])

    @property
    def qvel(self) -> NDArray[np.float64]:
        return _read_only(self.flat[self.layout[0] : self.layout[1]])

    @property
    def act(self) -> NDArray[np.float64]:
        return _read_only(self.flat[self.layout[1] : self.layout[2]])

    @property
    def ctrl(self) -> NDArray[np.float64]:
        return _read_only(self.flat[self.layout[2] : self.layout[3]])

    @property
    def state(self) -> NDArray[np.float64]:
        """qpos | qvel | act | ctrl in one array."""
        return _read_only(self.flat[: self.layout[3]])

    @property
    def actuator_length(self) -> NDArray[np.float64]:
        return _read_only(self.flat[self.layout[3] : self.layout[4]])

    @property
    def actuator_force(self) -> NDArray[np.float64]:
        return _read_only(self.flat[self.layout[4] : self.layout[5]])

    @property
    def body_pos(self) -> NDArray[np.float64]:
        """World positions of the body frames, (nbody, 3)."""
        return _read_only(self.flat[self.layout[6] : self.layout[7]].reshape(-1, 3))

    @property
    def geom_pos(self) -> NDArray[np.float64]:
        """World positions of the geom centres, (ngeom, 3)."""
        return _read_only(self.flat[self.layout[7] : self.layout[8]].reshape(-1, 3))

    @property
    def geom_mat(self) -> NDArray[np.float64]:
        """World orientations of the geoms, (ngeom, 9) row-major rotation matrices."""
        return _read_only(self.flat[self.layout[8] : self.layout[9]].reshape(-1, 9))

    @property
    def qfrc_constraint(self) -> NDArray[np.float64]:
        """Generalized constraint forces (contacts, joint limits, equalities), (nv,)."""
        return _read_only(self.flat[self.layout[9] :])

    @property
    def active_contacts(self) -> tuple[NDArray[np.float64], NDArray[np.int32]]:
        """(depth, geom pairs) of the kept contacts that MuJoCo treats as constraints."""
        if not self.contact_exclude.any():
            return self.contact_depth, self.contact_geom
        keep = self.contact_exclude == 0
        return self.contact_depth[keep], self.contact_geom[keep]

    @property
    def warning_counts(self) -> NDArray[np.int32]:
        return np.frombuffer(self.warnings, dtype=np.int32)


def _geom_thickness(model: mujoco.MjModel) -> NDArray[np.float64]:
    """Smallest half-extent of each geom: how deep another geom can go before reaching its core."""
    size = model.geom_size
    thick = np.empty(model.ngeom)
    for g in range(model.ngeom):
        kind = int(model.geom_type[g])
        if kind in (_PLANE, _HFIELD):
            thick[g] = math.inf
        elif kind in (_SPHERE, _CAPSULE):
            thick[g] = size[g, 0]
        elif kind == _CYLINDER:
            thick[g] = min(size[g, 0], size[g, 1])
        elif kind in (_ELLIPSOID, _BOX):
            thick[g] = size[g, :3].min()
        else:  # mesh, sdf: use the bounding box
            thick[g] = float(model.geom_aabb[g, 3:6].min())
    return thick


def _collision_mask(model: mujoco.MjModel) -> NDArray[np.bool_]:
    """geom x geom: could MuJoCo's collision filter ever produce a contact for this pair."""
    body = model.geom_bodyid
    weld = model.body_weldid[body]
    weld_parent = model.body_weldid[model.body_parentid[model.body_weldid[body]]]
    ct, ca = model.geom_contype, model.geom_conaffinity
    mask = ((ct[:, None] & ca[None, :]) != 0) | ((ct[None, :] & ca[:, None]) != 0)
    mask &= weld[:, None] != weld[None, :]
    if not model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT:
        parent = (weld[:, None] == weld_parent[None, :]) | (weld[None, :] == weld_parent[:, None])
        parent &= (weld[:, None] != 0) & (weld[None, :] != 0)
        mask &= ~parent
    for sig in model.exclude_signature[: model.nexclude]:
        b1, b2 = int(sig) >> 16, int(sig) & 0xFFFF
        pair = ((body[:, None] == b1) & (body[None, :] == b2)) | (
            (body[:, None] == b2) & (body[None, :] == b1)
        )
        mask &= ~pair
    pairs = zip(model.pair_geom1[: model.npair], model.pair_geom2[: model.npair], strict=True)
    for g1, g2 in pairs:
        mask[g1, g2] = mask[g2, g1] = True
    np.fill_diagonal(mask, False)
    return mask


def _velocity_limits(model: mujoco.MjModel) -> NDArray[np.float64]:
    """Per dof: a speed no simulation of this model reaches unless it is blowing up.

    Linear dofs: crossing the whole model (stat.extent) within one timestep; angular dofs: a
    full turn within one timestep, beyond which the integrator cannot resolve the motion.
    """
    h = model.opt.timestep
    jtype = model.jnt_type[model.dof_jntid]
    linear = (jtype == mujoco.mjtJoint.mjJNT_SLIDE).copy()
    for j in np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE):
        adr = model.jnt_dofadr[j]
        linear[adr : adr + 3] = True
    return np.where(linear, max(model.stat.extent, 1.0) / h, 2 * math.pi / h)


def _actuator_joints(model: mujoco.MjModel) -> tuple[tuple[int, float], ...]:
    """For each actuator driving one hinge or slide joint: (its qpos index, gear); else -1."""
    out = []
    scalar_joints = (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)
    for i in range(model.nu):
        joint = int(model.actuator_trnid[i, 0])
        if (model.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_JOINT and joint >= 0
                and model.jnt_type[joint] in scalar_joints):
            out.append((int(model.jnt_qposadr[joint]), float(model.actuator_gear[i, 0])))
        else:
            out.append((-1, 1.0))
    return tuple(out)


def _limited_joints(model: mujoco.MjModel) -> tuple[tuple[int, int, float, float], ...]:
    scalar = (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)
    return tuple(
        (int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j]), float(model.jnt_range[j, 0]),
         float(model.jnt_range[j, 1]))
        for j in range(model.njnt) if model.jnt_limited[j] and model.jnt_type[j] in scalar)


def _initial_overlap(model: mujoco.MjModel, thickness_pairs: int) -> NDArray[np.float64]:
    """Depth of contacts present at the model's reference pose: overlap the model itself allows."""
    allowed = np.zeros((thickness_pairs, thickness_pairs))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    if data.ncon:
        c = data.contact
        depth = c.includemargin - c.dist
        for (g1, g2), dep, excl in zip(c.geom, depth, c.exclude, strict=True):
            if excl == 0 and dep > 0:
                allowed[g1, g2] = allowed[g2, g1] = max(allowed[g1, g2], float(dep))
    return allowed


@dataclass(frozen=True, eq=False)
class ModelFacts:
    """Constants of one MjModel that the detectors use. Built once; never touches MjData again."""

    name: str
    timestep: float
    frame_skip: int
    nq: int
    nv: int
    na: int
    nu: int
    nbody: int
    ngeom: int
    total_mass: float
    gravity: float
    extent: float
    geom_body: NDArray[np.int32]
    geom_thickness: NDArray[np.float64]
    collide: NDArray[np.bool_]
    same_tree: NDArray[np.bool_]
    initial_overlap: NDArray[np.float64]
    geom_movable: NDArray[np.bool_]  # on a body that is not welded to the world
    velocity_limit: NDArray[np.float64]
    body_names: tuple[str, ...]
    geom_names: tuple[str, ...]
    actuator_joint: tuple[tuple[int, float], ...]  # (qpos index or -1, gear) per actuator
    limited_joints: tuple[tuple[int, int, float, float], ...]  # hinge/slide: qpos, dof, range

    @classmethod
    def from_model(cls, model: mujoco.MjModel, frame_skip: int = 1, name: str = "") -> ModelFacts:
        if frame_skip < 1:
            raise ValueError(f"frame_skip must be >= 1, got {frame_skip}")
        thick = _geom_thickness(model)
        collide = _collision_mask(model)
        root = model.body_rootid[model.geom_bodyid]
        same_tree = (root[:, None] == root[None, :]) & (root[:, None] != 0)
        return cls(
            name=name or model.names.split(b"\0", 1)[0].decode(),
            timestep=float(model.opt.timestep),
            frame_skip=int(frame_skip),
            nq=model.nq, nv=model.nv, na=model.na, nu=model.nu,
            nbody=model.nbody, ngeom=model.ngeom,
            total_mass=float(model.body_mass.sum()),
            gravity=float(np.linalg.norm(model.opt.gravity)),
            extent=float(model.stat.extent),
            geom_body=model.geom_bodyid.astype(np.int32),
            geom_thickness=thick,
            collide=collide,
            same_tree=same_tree,
            initial_overlap=_initial_overlap(model, model.ngeom),
            geom_movable=model.body_weldid[model.geom_bodyid] != 0,
            velocity_limit=_velocity_limits(model),
            body_names=tuple(model.body(i).name or f"body{i}" for i in range(model.nbody)),
            geom_names=tuple(model.geom(i).name or f"geom{i}" for i in range(model.ngeom)),
            actuator_joint=_actuator_joints(model),
            limited_joints=_limited_joints(model),
        )


_new_tuple = tuple.__new__
_EMPTY_F = np.zeros(0)
_EMPTY_F.flags.writeable = False
_EMPTY_G = np.zeros((0, 2), dtype=np.int32)
_EMPTY_G.flags.writeable = False
_EMPTY_I = np.zeros(0, dtype=np.int32)
_EMPTY_I.flags.writeable = False


def snapshot_layout(nq: int, nv: int, na: int, nu: int, nbody: int = 0,
                    ngeom: int = 0) -> tuple[int, ...]:
    """Cut points of Snapshot.flat: ends of qpos, qvel, act, ctrl, actuator lengths, forces,
    energies, body positions, geom positions and geom orientations; the generalized
    constraint forces run to the end."""
    parts = (nq, nv, na, nu, nu, nu, 2, 3 * nbody, 3 * ngeom, 9 * ngeom)
    return tuple(int(x) for x in np.cumsum(parts))


class SnapshotReader:
    """Reads one MjData into Snapshots; holds cached views, so build one per (model, data).

    `contact_floor`: contacts no deeper than this (m) are left out of the snapshot, since no
    detector looks at them; the deepest contact is always reported in `max_depth`.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData,
                 contact_floor: float = -math.inf) -> None:
        self._model = model
        self._data = data
        self._energy = data.energy
        self._parts = (data.qpos, data.qvel, data.act, data.ctrl, data.actuator_length,
                       data.actuator_force, data.energy, data.xpos.reshape(-1),
                       data.geom_xpos.reshape(-1), data.geom_xmat.reshape(-1),
                       data.qfrc_constraint)
        for name, view in (("xpos", self._parts[-4]), ("geom_xpos", self._parts[-3]),
                           ("geom_xmat", self._parts[-2])):
            if not np.shares_memory(view, getattr(data, name)):
                raise TypeError(f"MjData.{name} is not contiguous; cannot take a flat view")
        self._layout = snapshot_layout(model.nq, model.nv, model.na, model.nu, model.nbody,
                                       model.ngeom)
        self._warning = data.warning.number
        if self._warning.dtype != np.int32:
            raise TypeError(f"MjData.warning.number has dtype {self._warning.dtype}, not int32")
        # The contact list wrapper reads ncon on every field access, so one can be kept; its
        # field arrays are views into MjData's arena and must be copied.
        self._contact = data.contact
        self.contact_floor = contact_floor
        # With one margin and one gap for every geom and no explicit pairs, every contact's
        # includemargin is the same number, and the deepest contact is one min() away.
        same = (model.npair == 0 and np.ptp(model.geom_margin) == 0
                and np.ptp(model.geom_gap) == 0) if model.ngeom else False
        self._uniform_margin = (float(2 * (model.geom_margin[0] - model.geom_gap[0]))
                                if same else None)

    def read(self, frame: int, after_reset: bool = False) -> Snapshot:
        d, m = self._data, self._model
        # MuJoCo fills MjData.energy inside every substep only when mjENBL_ENERGY is set (3-4%
        # of env.step); two calls once per env step, from the kinematics and mass matrix that
        # mj_step left, give the same residual tails (measured on the eleven v5 envs). They
        # write only MjData.energy, an output nothing in the dynamics reads.
        mujoco.mj_energyPos(m, d)
        mujoco.mj_energyVel(m, d)
        flat = np.concatenate(self._parts)
        depth, geom, exclude, max_depth = _EMPTY_F, _EMPTY_G, _EMPTY_I, 0.0
        if d.ncon:
            con = self._contact
            if self._uniform_margin is None:
                max_depth = float((con.includemargin - con.dist).max())
            else:
                max_depth = self._uniform_margin - float(con.dist.min())
            if max_depth > self.contact_floor:
                all_depth = con.includemargin - con.dist
                keep = all_depth > self.contact_floor
                depth, geom, exclude = all_depth[keep], con.geom[keep], con.exclude[keep]
        energy = self._energy
        # tuple.__new__ skips NamedTuple's Python-level __new__: this runs every env step.
        return _new_tuple(Snapshot, (frame, d.time, float(energy[0] + energy[1]), flat,
                                     self._layout, max_depth, depth, geom, exclude,
                                     self._warning.tobytes(), after_reset))


class RayCaster(Protocol):
    """The geometry queries the tunnelling detector needs, answered behind the adapter."""

    def end_of_step_poses(self, frame: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Geom centres (ngeom, 3) and orientations (ngeom, 9) at the end of the current step
        (the snapshot's lag one substep behind)."""
        ...

    def crosses(self, geom: int, start: NDArray[np.float64], end: NDArray[np.float64]) -> float:
        """Fraction in [0, 1] along start -> end (in `geom`'s own frame) where the segment
        meets geom's surface, or -1 when it does not."""
        ...


class MujocoRays:
    """Exact segment/geom intersection (mju_rayGeom) and end-of-step kinematics.

    mj_ray would be one call, but it ignores collision filters and skips invisible geoms; the
    candidate lists are short, and the detector only asks after a cheap prefilter. The
    end-of-step poses come from mj_kinematics on a private MjData (the live one is only read).
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self._model = model
        self._data = data
        self._scratch = mujoco.MjData(model)
        self._type = model.geom_type
        self._size = model.geom_size
        self._origin = np.zeros(3)
        self._identity = np.eye(3).reshape(-1)
        self._fresh_frame: int | None = None

    def end_of_step_poses(self, frame: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        scratch = self._scratch
        if self._fresh_frame != frame:
            scratch.qpos[:] = self._data.qpos
            scratch.mocap_pos[:] = self._data.mocap_pos
            scratch.mocap_quat[:] = self._data.mocap_quat
            mujoco.mj_kinematics(self._model, scratch)
            self._fresh_frame = frame
        return scratch.geom_xpos, scratch.geom_xmat

    def crosses(self, geom: int, start: NDArray[np.float64], end: NDArray[np.float64]) -> float:
        x = mujoco.mju_rayGeom(self._origin, self._identity, self._size[geom], start,
                               end - start, int(self._type[geom]))
        return x if 0.0 <= x <= 1.0 else -1.0

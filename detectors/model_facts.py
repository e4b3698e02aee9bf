"""ModelFacts: the constants of one MjModel that the detectors use, derived once.

Reads MjModel only (and a private MjData for the overlap at the reference pose); the per-step
adapter is detectors/snapshot.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

_PLANE, _HFIELD, _SPHERE, _CAPSULE, _ELLIPSOID, _CYLINDER, _BOX = 0, 1, 2, 3, 4, 5, 6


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

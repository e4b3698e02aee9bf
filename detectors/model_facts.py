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

from detectors.rays import castable
from detectors.snapshot import snapshot_layout
from detectors.substeps import linear_coordinates

STANDARD_GRAVITY = 9.80665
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


def _contact_time_constants(model: mujoco.MjModel) -> NDArray[np.float64]:
    """geom x geom: the time constant (s) of the soft contact MuJoCo would make for the pair.

    Mixes the two geoms' solref as MuJoCo does (priority first, then the mixing rule), applies
    explicit pairs, and the timestep floor of `refsafe` (timeconst >= 2 * timestep). A
    stiffness given directly (negative solref) is read as the time constant 1/sqrt(k) of the
    same spring. How deep soft contacts sink in clean running scales with it (the
    penetration detector's soft allowance).

    The mixing rule depends on the MuJoCo release: up to 4.1 each geom has a `solmix` weight;
    from 4.2 one model-wide `option/solmix` says average (equal weights) or series
    (compliances add: tau = sqrt((tau1^2 + tau2^2) / 2), direct stiffnesses included). An
    average mixes two time constants only; where a geom gives its stiffness directly, the
    smaller solref wins (the direct one, or the stiffer of two direct ones). Each rule was read
    off `MjData.contact.solref` of real contacts (tests/detectors/test_model_facts.py)."""
    ref = model.geom_solref[:, 0].copy()
    direct = ref <= 0
    ref[direct] = 1.0 / np.sqrt(np.maximum(-ref[direct], 1e-12))
    r1, r2 = ref[:, None], ref[None, :]
    d1, d2 = direct[:, None], direct[None, :]
    weights = getattr(model, "geom_solmix", None)
    if weights is None and model.opt.solmix == mujoco.mjtSolMix.mjSOLMIX_SERIES:
        tau = np.sqrt((r1**2 + r2**2) / 2.0)
    else:
        if weights is None:
            w = np.full((len(ref), len(ref)), 0.5)
        else:
            m1, m2 = weights[:, None], weights[None, :]
            with np.errstate(invalid="ignore", divide="ignore"):
                w = np.where((m1 + m2) > 1e-15, m1 / (m1 + m2), 0.5)
        stiffest = np.where(d1 & d2, np.minimum(r1, r2), np.where(d1, r1, r2))
        tau = np.where(d1 | d2, stiffest, w * r1 + (1.0 - w) * r2)
    pri = model.geom_priority
    tau = np.where(pri[:, None] > pri[None, :], ref[:, None], tau)
    tau = np.where(pri[:, None] < pri[None, :], ref[None, :], tau)
    for g1, g2, solref in zip(model.pair_geom1[: model.npair], model.pair_geom2[: model.npair],
                              model.pair_solref[: model.npair], strict=True):
        t = solref[0] if solref[0] > 0 else 1.0 / math.sqrt(max(-solref[0], 1e-12))
        tau[g1, g2] = tau[g2, g1] = t
    if not model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_REFSAFE:
        tau = np.maximum(tau, 2.0 * model.opt.timestep)
    return tau


def _labels(model: mujoco.MjModel) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(body names, geom labels) a person can find in the model file: unnamed geoms by type,
    index and body."""
    bodies = tuple(model.body(b).name or f"#{b}" for b in range(model.nbody))
    labels = []
    for g in range(model.ngeom):
        kind = mujoco.mjtGeom(int(model.geom_type[g])).name.removeprefix("mjGEOM_").lower()
        body = bodies[int(model.geom_bodyid[g])]
        name = model.geom(g).name
        labels.append(f'geom "{name}" ({kind} #{g}, body "{body}")' if name
                      else f'geom #{g} ({kind}, body "{body}")')
    return bodies, tuple(labels)


def _velocity_limits(model: mujoco.MjModel) -> NDArray[np.float64]:
    """Per dof: a speed no simulation of this model reaches unless it is blowing up.

    Linear dofs: crossing the whole model (stat.extent) within one timestep; angular dofs: a
    quarter turn within one timestep, beyond which the integrator cannot resolve the motion
    (clean random running on the 55 corpus models peaks at 0.7 rad per timestep, a 2 cm
    cube spun by its own motor; a kick that spins a 5 g finger at 2 rad per timestep makes
    its limit and contact forces do thousands of joules of meaningless work).
    """
    h = model.opt.timestep
    jtype = model.jnt_type[model.dof_jntid]
    linear = (jtype == mujoco.mjtJoint.mjJNT_SLIDE).copy()
    for j in np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE):
        adr = model.jnt_dofadr[j]
        linear[adr : adr + 3] = True
    return np.where(linear, max(model.stat.extent, 1.0) / h, 0.5 * math.pi / h)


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


def _robot_size(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    """Largest side of the bounding box of the movable geoms (bounding spheres) at the
    reference pose: the size of what moves. MuJoCo's stat.extent counts floor planes too (85
    for a quadruped on a large floor)."""
    moving = np.flatnonzero(model.body_weldid[model.geom_bodyid] != 0)
    if not moving.size:
        return float(model.stat.extent)
    rb = model.geom_rbound[moving, None]
    pos = data.geom_xpos[moving]
    return float(((pos + rb).max(axis=0) - (pos - rb).min(axis=0)).max())


def _initial_overlap(model: mujoco.MjModel, data: mujoco.MjData) -> NDArray[np.float64]:
    """Depth of contacts present at the model's reference pose: overlap the model itself allows."""
    allowed = np.zeros((model.ngeom, model.ngeom))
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
    moving_mass: float  # of the bodies not welded to the world
    size: float  # of what moves, at the reference pose (model units)
    units_per_metre: float  # model length units in a metre, read off gravity (1, 100 for cm)
    gravity: float
    geom_body: NDArray[np.int32]
    geom_thickness: NDArray[np.float64]
    collide: NDArray[np.bool_]
    same_tree: NDArray[np.bool_]
    initial_overlap: NDArray[np.float64]
    geom_movable: NDArray[np.bool_]  # on a body that is not welded to the world
    geom_castable: NDArray[np.bool_]  # a crossing of its surface can be tested (rays.py)
    geom_rbound: NDArray[np.float64]  # radius of the geom's bounding sphere, m
    geom_box: NDArray[np.float64]  # bounding box in the geom's frame: centre | half-sides
    contact_time: NDArray[np.float64]  # geom x geom: soft-contact time constant, s
    velocity_limit: NDArray[np.float64]
    body_names: tuple[str, ...]
    geom_labels: tuple[str, ...]  # for messages: name or index, type, body
    actuator_joint: tuple[tuple[int, float], ...]  # (qpos index or -1, gear) per actuator
    limited_joints: tuple[tuple[int, int, float, float], ...]  # hinge/slide: qpos, dof, range
    linear_qpos: NDArray[np.intp]  # coordinates integrated linearly (substeps.py)
    linear_dof: NDArray[np.intp]
    layout: tuple[int, ...]  # cut points of Snapshot.flat for this model

    @classmethod
    def from_model(cls, model: mujoco.MjModel, frame_skip: int = 1, name: str = "") -> ModelFacts:
        if frame_skip < 1:
            raise ValueError(f"frame_skip must be >= 1, got {frame_skip}")
        thick = _geom_thickness(model)
        collide = _collision_mask(model)
        root = model.body_rootid[model.geom_bodyid]
        same_tree = (root[:, None] == root[None, :]) & (root[:, None] != 0)
        bodies, labels = _labels(model)
        moving = model.body_weldid != 0
        lin_qpos, lin_dof = linear_coordinates(model)
        reference = mujoco.MjData(model)
        mujoco.mj_forward(model, reference)
        g = float(np.linalg.norm(model.opt.gravity))
        # A model in centimetres has gravity 981 (a fly): a metre-based constant must be
        # converted. Only a power of ten is read as a unit; other gravities are other worlds.
        decade = math.log10(g / STANDARD_GRAVITY) if g > 0 else 0.0
        units_per_metre = 10.0 ** round(decade) if abs(decade - round(decade)) < 0.05 else 1.0
        return cls(
            name=name or model.names.split(b"\0", 1)[0].decode(),
            timestep=float(model.opt.timestep),
            frame_skip=int(frame_skip),
            nq=model.nq, nv=model.nv, na=model.na, nu=model.nu,
            nbody=model.nbody, ngeom=model.ngeom,
            moving_mass=float(model.body_mass[moving].sum()),
            size=_robot_size(model, reference),
            units_per_metre=units_per_metre,
            gravity=float(np.linalg.norm(model.opt.gravity)),
            geom_body=model.geom_bodyid.astype(np.int32),
            geom_thickness=thick,
            collide=collide,
            same_tree=same_tree,
            initial_overlap=_initial_overlap(model, reference),
            geom_movable=model.body_weldid[model.geom_bodyid] != 0,
            geom_castable=castable(model),
            geom_rbound=model.geom_rbound.copy(),
            geom_box=model.geom_aabb.copy(),
            contact_time=_contact_time_constants(model),
            velocity_limit=_velocity_limits(model),
            body_names=bodies,
            geom_labels=labels,
            actuator_joint=_actuator_joints(model),
            limited_joints=_limited_joints(model),
            linear_qpos=lin_qpos,
            linear_dof=lin_dof,
            layout=snapshot_layout(model.nq, model.nv, model.na, model.nu, model.nbody,
                                   model.ngeom, lin_qpos.size),
        )

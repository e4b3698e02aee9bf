"""The MuJoCo adapter: the only module that reads MjData on every step.

`ModelFacts` (detectors/model_facts.py) are the constants the detectors need, derived once per
model. `SnapshotReader` turns the live MjData into an immutable `Snapshot` per env step with a
handful of numpy calls (array views into MjData are cached once, since MjData never
reallocates them). What only the substeps show (actuator work, the displacement no velocity
explains) comes from a `SubstepMeter` (detectors/substeps.py); the geometry queries of the
tunnelling detector from `MujocoRays` (detectors/rays.py).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import mujoco
import numpy as np
from numpy.typing import NDArray

from detectors.substeps import SubstepMeter, linear_coordinates

# Indices into MjData.warning (mjtWarning).
WARN_NAMES: tuple[str, ...] = (
    "INERTIA", "CONTACTFULL", "CNSTRFULL", "BADQPOS", "BADQVEL", "BADQACC", "BADCTRL",
)
BAD_STATE_WARNINGS: tuple[int, ...] = (1, 2, 3, 4, 5, 6)



def _read_only(view: NDArray[np.float64]) -> NDArray[np.float64]:
    view.flags.writeable = False
    return view


class Snapshot(NamedTuple):
    """Physics state after one env step (or a reset). Immutable: a tuple over private copies.

    One copy of MjData's vectors (`flat`, cut by `layout` into qpos | qvel | act | ctrl |
    actuator_length | actuator_force | energy (potential, kinetic) | body positions | geom
    positions | geom orientations | qfrc_constraint | metered work | displacement error |
    its slack) keeps the read to a few numpy calls. Body and geom poses are those of the end
    of the step (mj_kinematics on a private MjData: the ones mj_step leaves lag a substep,
    a whole step at frame_skip 1). The named parts are read-only views; the detectors read
    `flat`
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
        return _read_only(self.flat[self.layout[9] : self.layout[10]])

    @property
    def work(self) -> float:
        """Work of actuators and gravity compensation over the step, metered per substep
        (J); NaN where the env's substeps are not metered."""
        return float(self.flat[self.layout[10]])

    @property
    def constraint_work(self) -> float:
        """The part of `work` done by constraint forces (contacts, limits, equalities)."""
        return float(self.flat[self.layout[10] + 1])

    @property
    def displacement_error(self) -> NDArray[np.float64]:
        """Per linearly integrated coordinate (substeps.linear_coordinates): the change of
        position over the step that its velocities do not explain (0 where not metered)."""
        return _read_only(self.flat[self.layout[11] : self.layout[12]])

    @property
    def displacement_slack(self) -> NDArray[np.float64]:
        """How much of that error the integrator itself allows (0 but for RK4)."""
        return _read_only(self.flat[self.layout[12] : self.layout[13]])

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


_new_tuple = tuple.__new__
_EMPTY_F = np.zeros(0)
_EMPTY_F.flags.writeable = False
_EMPTY_G = np.zeros((0, 2), dtype=np.int32)
_EMPTY_G.flags.writeable = False
_EMPTY_I = np.zeros(0, dtype=np.int32)
_EMPTY_I.flags.writeable = False


def snapshot_layout(nq: int, nv: int, na: int, nu: int, nbody: int = 0,
                    ngeom: int = 0, nlinear: int = 0) -> tuple[int, ...]:
    """Cut points of Snapshot.flat: ends of qpos, qvel, act, ctrl, actuator lengths, forces,
    energies, body positions, geom positions, geom orientations, generalized constraint
    forces, metered work and its constraints' part, displacement errors and their slack
    (`nlinear` coordinates)."""
    parts = (nq, nv, na, nu, nu, nu, 2, 3 * nbody, 3 * ngeom, 9 * ngeom, nv, 2, nlinear,
             nlinear)
    return tuple(int(x) for x in np.cumsum(parts))


class SnapshotReader:
    """Reads one MjData into Snapshots; holds cached views, so build one per (model, data).

    `contact_floor`: contacts no deeper than this (m) are left out of the snapshot, since no
    detector looks at them; the deepest contact is always reported in `max_depth`. `meter`:
    the substep meter stepping this data, if its env could be metered. `poses=False`: no
    detector reads body or geom poses (nothing can tunnel), so the end-of-step kinematics are
    not computed and the snapshot holds MjData's own, a substep old.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData,
                 contact_floor: float = -math.inf, meter: SubstepMeter | None = None,
                 poses: bool = True) -> None:
        self._model = model
        self._data = data
        self._energy = data.energy
        self._qpos = data.qpos
        # End-of-step kinematics on a private MjData: the live one is only read.
        self._scratch = mujoco.MjData(model) if poses else None
        pose = self._scratch if self._scratch is not None else data
        self._pose_qpos = pose.qpos
        nlin = linear_coordinates(model)[0].size
        if meter is not None and meter.installed:
            metered = meter.out
        else:  # nothing metered: work unknown, no displacement judged
            metered = np.zeros(2 + 2 * nlin)
            metered[:2] = np.nan
        self._parts = (data.qpos, data.qvel, data.act, data.ctrl, data.actuator_length,
                       data.actuator_force, data.energy, pose.xpos.reshape(-1),
                       pose.geom_xpos.reshape(-1), pose.geom_xmat.reshape(-1),
                       data.qfrc_constraint, metered)
        for name, view in (("xpos", self._parts[7]), ("geom_xpos", self._parts[8]),
                           ("geom_xmat", self._parts[9])):
            if not np.shares_memory(view, getattr(pose, name)):
                raise TypeError(f"MjData.{name} is not contiguous; cannot take a flat view")
        self._layout = snapshot_layout(model.nq, model.nv, model.na, model.nu, model.nbody,
                                       model.ngeom, nlin)
        self._warning = data.warning.number
        if self._warning.dtype != np.int32:
            raise TypeError(f"MjData.warning.number has dtype {self._warning.dtype}, not int32")
        self._mocap = model.nmocap > 0
        # The contact list wrapper reads ncon on every field access, so one can be kept; its
        # field arrays are views into MjData's arena and must be copied.
        self._contact = data.contact
        self.contact_floor = contact_floor
        # Contacts with a flex have no geom (-1) on that side; no geom threshold applies.
        self._flex = model.nflex > 0
        # With one margin and one gap for every geom and no explicit pairs, every contact's
        # includemargin is the same number, and the deepest contact is one min() away.
        same = (model.npair == 0 and not self._flex and np.ptp(model.geom_margin) == 0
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
        pose = self._scratch
        if pose is not None:
            self._pose_qpos[:] = self._qpos
            if self._mocap:
                pose.mocap_pos[:] = d.mocap_pos
                pose.mocap_quat[:] = d.mocap_quat
            mujoco.mj_kinematics(m, pose)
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
                geom = con.geom
                if self._flex:
                    keep &= (geom >= 0).all(axis=1)
                depth, geom, exclude = all_depth[keep], geom[keep], con.exclude[keep]
        energy = self._energy
        # tuple.__new__ skips NamedTuple's Python-level __new__: this runs every env step.
        return _new_tuple(Snapshot, (frame, d.time, float(energy[0] + energy[1]), flat,
                                     self._layout, max_depth, depth, geom, exclude,
                                     self._warning.tobytes(), after_reset))

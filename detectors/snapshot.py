"""The MuJoCo adapter: the only module that reads MjData on every step.

`ModelFacts` (detectors/model_facts.py) are the constants the detectors need, derived once per
model. `SnapshotReader`
turns the live MjData into an immutable `Snapshot` per env step with a handful of numpy calls
(array views into MjData are cached once, since MjData never reallocates them). `MujocoRays`
answers the one geometry query a detector needs, behind a small protocol.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray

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

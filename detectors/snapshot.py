"""The MuJoCo adapter: the only module that reads MjData on every step.

`ModelFacts` (detectors/model_facts.py) are the constants the detectors need, derived once per
model. `SnapshotReader` turns the live MjData into an immutable `Snapshot` per env step with a
handful of numpy calls (array views into MjData are cached once, since MjData never
reallocates them). What only the substeps show (actuator work, the displacement no velocity
explains) comes from a `SubstepMeter` (detectors/substeps.py); the geometry queries of the
tunnelling detector from `MujocoRays` (detectors/rays.py).
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import mujoco
import numpy as np
from numpy.typing import NDArray

from detectors.native import NO_PREVIOUS, NativeLib, ReaderStruct, load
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


@dataclass(frozen=True, eq=False)
class QuickTest:
    """What the detectors' quick test reads (DetectorSuite.clean_at_a_glance, whose numbers
    these are), for the native reader to run it as it reads: see hot_path.c's sg_quick_test.
    """

    state_weight: NDArray[np.float64]  # over Snapshot.flat
    penetration: bool
    alarm: NDArray[np.float64]  # (ngeom, ngeom) contact depth that fails the test
    tunnels: bool  # tunnelling.paths_to_cast's triggers and broad phase:
    positions: slice
    jump_sq: NDArray[np.float64]  # per geom
    enter_depth: NDArray[np.float64]  # geom x geom
    thickness: NDArray[np.float64]
    rbound: NDArray[np.float64]
    candidate_ptr: NDArray[np.int64]
    candidate_idx: NDArray[np.int64]
    min_thickness: float
    min_enter: float
    orientations: slice
    box_centre: NDArray[np.float64]  # (ngeom, 3)
    box_half: NDArray[np.float64]
    kinematics: bool  # RK4's own displacement test
    error: slice
    slack: slice
    kinematics_tol: NDArray[np.float64]
    slack_scale: float
    energy: bool
    metered: bool  # else the end-of-step work estimate from these three:
    force: slice
    work_gear: NDArray[np.float64]
    work_index: NDArray[np.int64]
    exact: bool
    work_at: int
    kinetic_at: int
    tol_j: float
    reset_tol_j: float
    consistency_ratio: float
    instability: bool
    step_time: float
    time_tol: float
    huge: float  # |x| limit; the squared norms of action and observation against huge^2
    huge_sq: float


# Rows of one allocation handed out as Snapshot.flat: a row costs a view, not an allocation,
# and its address is known without asking numpy.
_POOL_ROWS = 64


class SnapshotReader:
    """Reads one MjData into Snapshots; holds cached views, so build one per (model, data).

    `contact_floor`: contacts no deeper than this (m) are left out of the snapshot, since no
    detector looks at them; the deepest contact is always reported in `max_depth`. `meter`:
    the substep meter stepping this data, if its env could be metered. `poses=False`: no
    detector reads body or geom poses (nothing can tunnel), so the end-of-step kinematics are
    not computed and the snapshot holds MjData's own, a substep old. `native`: read with the
    C hot path (detectors/native) where it loads; `backend` says which one reads.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData,
                 contact_floor: float = -math.inf, meter: SubstepMeter | None = None,
                 poses: bool = True, native: bool = True) -> None:
        self._model = model
        self._data = data
        self._energy = data.energy
        self._qpos = data.qpos
        # End-of-step kinematics on a private MjData: the live one is only read.
        self._scratch = mujoco.MjData(model) if poses else None
        pose = self._scratch if self._scratch is not None else data
        self._pose_qpos = pose.qpos
        nlin = linear_coordinates(model)[0].size
        self._meter = meter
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
        found = load() if native else "native=False"
        self._native: NativeLib | None = None if isinstance(found, str) else found
        self.backend = "numpy" if self._native is None else "native"
        # the native reader closes the native meter's env steps itself (SubstepMeter.finish)
        self.native_reason = found if isinstance(found, str) else ""
        self._struct: ReaderStruct | None = None
        self._quick: QuickTest | None = None
        if self._native is not None:
            self._struct = self._native_struct()
        self.closes_meter = bool(self._struct is not None and self._struct.meter)

    def _native_struct(self) -> ReaderStruct:
        model, data = self._model, self._data
        self._part_address = np.array([p.ctypes.data for p in self._parts], dtype=np.int64)
        self._part_length = np.array([p.size for p in self._parts], dtype=np.int64)
        self._size = int(self._part_length.sum())
        if self._size != self._layout[-1]:
            raise TypeError(f"snapshot parts hold {self._size} numbers, layout {self._layout}")
        self._pool = np.empty((_POOL_ROWS, self._size))
        self._pool_rows: list[NDArray[np.float64]] = []
        self._pool_row = _POOL_ROWS  # the first read allocates
        # what the C reader builds a Snapshot from (hot_path.c's sg_py_read)
        self._proto = (Snapshot, self._layout, _EMPTY_F, _EMPTY_G, _EMPTY_I)
        self._pool_base = 0
        self._last_flat: NDArray[np.float64] | None = None
        meter = self._meter
        struct = ReaderStruct(
            m=model._address, d=data._address,
            pose=self._scratch._address if self._scratch is not None else 0,
            meter=meter.native_struct_address if meter is not None and meter.installed else 0,
            nparts=len(self._parts), part_address=self._part_address.ctypes.data,
            part_length=self._part_length.ctypes.data, size=self._size,
            mocap=int(self._mocap), flex=int(self._flex), floor=self.contact_floor)
        self._struct_address = ctypes.addressof(struct)
        self._grow_kept(struct, 64)
        return struct

    def _grow_kept(self, struct: ReaderStruct, capacity: int) -> None:
        """Buffers the C reader copies the kept contacts into (it counts past the end)."""
        self._kept_depth = np.zeros(capacity)
        self._kept_geom = np.zeros((capacity, 2), dtype=np.int32)
        self._kept_exclude = np.zeros(capacity, dtype=np.int32)
        struct.capacity = capacity
        struct.kept_depth = self._kept_depth.ctypes.data
        struct.kept_geom = self._kept_geom.ctypes.data
        struct.kept_exclude = self._kept_exclude.ctypes.data

    def set_quick_test(self, quick: QuickTest | None) -> None:
        """Run `quick` as each snapshot is read (native reader only: `read_tested`)."""
        struct = self._struct
        if struct is None:
            return
        self._quick = quick  # its arrays must outlive the struct's pointers to them
        struct.glance = int(quick is not None)
        if quick is None:
            return
        ngeom = int(quick.alarm.shape[0])
        struct.state_weight = quick.state_weight.ctypes.data
        struct.penetration = int(quick.penetration)
        struct.alarm = quick.alarm.ctypes.data if quick.alarm.size else 0
        struct.ngeom = ngeom
        struct.tunnels = int(quick.tunnels)
        struct.positions_at = quick.positions.start
        if quick.tunnels:
            sizes = {"positions": (quick.positions.stop - quick.positions.start) // 3,
                     "jump_sq": quick.jump_sq.size, "thickness": quick.thickness.size,
                     "rbound": quick.rbound.size, "candidate_ptr": quick.candidate_ptr.size - 1,
                     "enter_depth": quick.enter_depth.shape[0], "alarm": ngeom}
            if len(set(sizes.values())) != 1:
                raise ValueError(f"QuickTest geom counts disagree: {sizes}")
            struct.jump_sq = quick.jump_sq.ctypes.data
            struct.enter_depth = quick.enter_depth.ctypes.data
            struct.thickness = quick.thickness.ctypes.data
            struct.rbound = quick.rbound.ctypes.data
            struct.candidate_ptr = quick.candidate_ptr.ctypes.data
            struct.candidate_idx = (quick.candidate_idx.ctypes.data
                                    if quick.candidate_idx.size else 0)
            self._moved_sq = np.zeros(ngeom)
            struct.moved_sq = self._moved_sq.ctypes.data
            if quick.box_centre.shape != (ngeom, 3) or quick.box_half.shape != (ngeom, 3):
                raise ValueError(f"QuickTest boxes are {quick.box_centre.shape}, "
                                 f"{quick.box_half.shape}; expected ({ngeom}, 3)")
            struct.orientations_at = quick.orientations.start
            struct.box_centre = quick.box_centre.ctypes.data
            struct.box_half = quick.box_half.ctypes.data
        struct.min_thickness, struct.min_enter = quick.min_thickness, quick.min_enter
        struct.kinematics = int(quick.kinematics)
        struct.error_at, struct.slack_at = quick.error.start, quick.slack.start
        struct.nlin = quick.error.stop - quick.error.start
        struct.kinematics_tol = (quick.kinematics_tol.ctypes.data
                                 if quick.kinematics_tol.size else 0)
        struct.slack_scale = quick.slack_scale
        struct.energy_check = int(quick.energy)
        struct.metered = int(quick.metered)
        struct.force_at = quick.force.start
        struct.nforce = quick.work_gear.size
        struct.work_gear = quick.work_gear.ctypes.data if quick.work_gear.size else 0
        struct.work_index = quick.work_index.ctypes.data if quick.work_index.size else 0
        struct.exact = int(quick.exact)
        struct.work_at, struct.kinetic_at = quick.work_at, quick.kinetic_at
        struct.tol_j, struct.reset_tol_j = quick.tol_j, quick.reset_tol_j
        struct.consistency_ratio = quick.consistency_ratio
        struct.instability = int(quick.instability)
        struct.step_time, struct.time_tol = quick.step_time, quick.time_tol
        struct.huge, struct.huge_sq = quick.huge, quick.huge_sq

    def attach_ring(self, ring: Any) -> bool:
        """Push each step's state and action into `ring` (a StateRing) as the native read
        runs; False (nothing attached) without the native reader: the caller pushes."""
        if self._struct is None:
            return False
        self._ring = ring  # the struct points into its buffers
        self._struct.ring = ring.address
        return True

    def read_tested(self, frame: int, after_reset: bool = False, action: Any = None,
                    observation: Any = None,
                    reward: float | None = None) -> tuple[Snapshot, int]:
        """(snapshot, the quick test's failed bits against the snapshot this reader read
        before: 0 = clean at a glance, `action`, `observation` and `reward` included when an
        action is given; see detectors/native). Without the native reader or a quick test the
        bits are NO_PREVIOUS: the caller runs the Python test."""
        struct = self._struct
        if struct is None:
            return self.read(frame, after_reset), NO_PREVIOUS
        row = self._pool_row
        if row == _POOL_ROWS:
            self._pool = np.empty((_POOL_ROWS, self._size))
            self._pool_rows = list(self._pool)  # row views made once
            self._pool_base = self._pool.ctypes.data
            row = 0
        self._pool_row = row + 1
        flat = self._pool_rows[row]
        found, failed = self._native.read(  # type: ignore[union-attr]
            self._struct_address, self._pool_base + 8 * self._size * row, flat, frame,
            after_reset, action, observation, reward, self._proto)
        self._last_flat = flat  # the C reader keeps a pointer to it for the next test
        if found is not None:
            return found, failed
        # contacts were kept: copied out of the C reader's buffers
        kept = struct.kept
        if kept <= struct.capacity:
            depth, geom = self._kept_depth[:kept].copy(), self._kept_geom[:kept].copy()
            exclude = self._kept_exclude[:kept].copy()
        else:  # more than the buffers hold: this once from MjData, larger buffers next
            depth, geom, exclude = self._kept_contacts()
            self._grow_kept(struct, 2 * kept)
        return _new_tuple(Snapshot, (frame, self._data.time, struct.energy, flat,
                                     self._layout, struct.max_depth, depth, geom, exclude,
                                     self._warning.tobytes(), after_reset)), failed

    def _kept_contacts(self) -> tuple[NDArray[np.float64], NDArray[np.int32],
                                      NDArray[np.int32]]:
        con = self._contact
        all_depth = con.includemargin - con.dist
        keep = all_depth > self.contact_floor
        geom = con.geom
        if self._flex:
            keep &= (geom >= 0).all(axis=1)
        return all_depth[keep], geom[keep], con.exclude[keep]

    def read(self, frame: int, after_reset: bool = False) -> Snapshot:
        if self._struct is not None:
            return self.read_tested(frame, after_reset)[0]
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
                depth, geom, exclude = self._kept_contacts()
        energy = self._energy
        # tuple.__new__ skips NamedTuple's Python-level __new__: this runs every env step.
        return _new_tuple(Snapshot, (frame, d.time, float(energy[0] + energy[1]), flat,
                                     self._layout, max_depth, depth, geom, exclude,
                                     self._warning.tobytes(), after_reset))

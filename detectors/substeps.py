"""SubstepMeter: what only the substeps of an env step show, metered as they run.

An env step is `frame_skip` calls of mj_step; the guard sees MjData only before and after.
Two measures need the substeps themselves:

- Work. Forces change within the step (a stiff position servo, a muscle, a filter's
  activation), so end-of-step force times displacement misses by hundreds of joules on a
  stiff arm. In generalized coordinates the work of every transmission (joint, free joint,
  joint in parent, tendon, site, slider-crank, body) is one dot product per substep:
  h * qfrc_actuator . (v_before + v_after) / 2, the actuator force that mj_step applied
  against the mean velocity of the substep, which is what changes the kinetic energy.
  Gravity compensation (qfrc_gravcomp) is work from outside the model's energy too and is
  added, unless the joint routes it through the actuators already. With semi-implicit Euler
  and the implicit integrators the constraint forces (contacts, joint limits, equality
  constraints, a weld to a mocap body) are the ones the step applied too, so their work is
  added as well: what soft contacts and limits store and give back, and what a mocap body
  drags in, is then accounted for, and dE - W is the integrator's own error plus whatever
  changed the state with no force doing it (p99.9 below 0.6 J on 54 of the 55 corpus models
  under random actions, bench/robots). RK4 leaves only its last stage's forces in MjData:
  there the constraint work is not metered (`exact` False) and the energy detector's
  tolerance has to absorb what soft constraints store.
- Kinematic consistency. The same integrators make q_end - q_start equal h * sum(v_new) on
  every hinge, slide and free-joint translation, to rounding; a change of position that no
  velocity explains is a teleport (a bad state restore, a write into qpos). RK4 moves with its
  stage velocities, which MjData never holds: the trapezoid over each substep is used (from
  the velocity the substep began with), with the slack h/2 * sum|dv| the stage velocities can
  lie within.

The meter replaces `_step_mujoco_simulation` on one gymnasium MujocoEnv instance (never on the
class) with the same body stepped one substep at a time: the same mj_step calls in the same
order, so trajectories stay bit-identical. An env that overrides that method, or is no
MujocoEnv, is not metered (`reason` says why); the detectors then fall back to end-of-step
estimates and skip the kinematic check.
"""

from __future__ import annotations

import ctypes
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from detectors.native import MeterStruct, NativeLib, load


def linear_coordinates(model: mujoco.MjModel) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """(qpos indices, dof indices) of the coordinates integrated linearly, q += h * v:
    hinge and slide joints and the translation of free joints (quaternions are not)."""
    qpos, dof = [], []
    for j in range(model.njnt):
        kind, q, v = int(model.jnt_type[j]), int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j])
        if kind == mujoco.mjtJoint.mjJNT_FREE:
            qpos += [q, q + 1, q + 2]
            dof += [v, v + 1, v + 2]
        elif kind in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
            qpos.append(q)
            dof.append(v)
    return np.array(qpos, dtype=np.intp), np.array(dof, dtype=np.intp)


def _stacked(first: NDArray[np.float64], second: NDArray[np.float64]
             ) -> NDArray[np.float64] | None:
    """A read-only (2, n) view whose rows are `first` and `second`, when both lie in one
    buffer at a whole number of elements apart; None otherwise."""
    if first.shape != second.shape or first.ndim != 1 or first.strides != (8,):
        return None
    gap = second.__array_interface__["data"][0] - first.__array_interface__["data"][0]
    if gap <= 0 or gap % 8:
        return None
    view = np.lib.stride_tricks.as_strided(first, shape=(2, first.size), strides=(gap, 8),
                                           writeable=False)
    return view if np.array_equal(view[1], second) and np.shares_memory(view, second) else None


def _gymnasium_stepper() -> Any:
    try:
        from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
    except ImportError:  # gymnasium[mujoco] not installed: nothing to recognise
        return None
    return MujocoEnv._step_mujoco_simulation


class SubstepMeter:
    """Meters one (model, data) pair. `out` is work (J) | the constraints' part of it |
    displacement error | slack, one array updated in place at `finish()`, so that a snapshot
    reader can keep a view of it.

    A substep costs two copies: the velocity it ended with and the forces it applied (the
    [qfrc_actuator; qfrc_constraint] rows, one strided view of MjData's arena, plus
    qfrc_gravcomp where it counts). Work and velocity sums are formed once, at `finish`.
    Work over a substep is the trapezoid h * f . (v_before + v_after) / 2: it is what moves
    the kinetic energy, and it stays right for impulsive forces (a contact or joint limit
    that reverses a velocity does no work; h * f . v_after would credit it twice the body's
    kinetic energy and hide a kick of the same step).
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData,
                 native: bool = True) -> None:
        self._model = model
        self._data = data
        self._h = float(model.opt.timestep)
        self._rk4 = int(model.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_RK4)
        # Every force the step applied is metered: dE - W is integration error and tampering.
        self.exact = not self._rk4
        self.lin_qpos, self.lin_dof = linear_coordinates(model)
        n, nq, nv = self.lin_qpos.size, model.nq, model.nv
        self.out = np.zeros(2 + 2 * n)
        self.out[:2] = np.nan
        self._err = self.out[2 : 2 + n]
        self._slack = self.out[2 + n :]
        # MjData never reallocates its arrays: views taken once (each access makes a new one)
        self._qpos, self._qvel, self._ctrl = data.qpos, data.qvel, data.ctrl
        self._q_start = np.zeros(nq)
        rows = _stacked(data.qfrc_actuator, data.qfrc_constraint)
        if rows is None:  # not one arena block: copy the two arrays apart
            rows = np.zeros((2, nv))
            self._apart: tuple[NDArray[np.float64], ...] = (data.qfrc_actuator,
                                                              data.qfrc_constraint)
        else:
            self._apart = ()
        self._rows = rows
        gravcomp = bool(model.body_gravcomp.any())
        routed = model.jnt_actgravcomp[model.dof_jntid].astype(bool) if nv else np.zeros(0)
        # Gravity compensation on joints that route it through qfrc_actuator is counted there.
        self._gravcomp = data.qfrc_gravcomp if gravcomp and not routed.all() else None
        self._gravcomp_mask = (~routed).astype(np.float64)
        self._capacity = 0
        self._grow(8)
        self._substeps = 0
        self._fresh: dict[int, NDArray[np.float64]] = {}  # substep -> velocity it began with
        # Coordinates stored in order (no free or ball joint): slices instead of gathers.
        self._plain = (n == nq == nv and bool((self.lin_qpos == np.arange(nq)).all())
                       and bool((self.lin_dof == np.arange(nv)).all()))
        self.installed = False
        self.reason = "not installed"
        # The C loop (detectors/native) meters the same quantities in one call per env step.
        found = load() if native else "native=False"
        self.backend = "numpy"
        self.native_reason = found if isinstance(found, str) else ""
        self._native: NativeLib | None = None if isinstance(found, str) else found
        self._struct: MeterStruct | None = None
        if self._native is not None:
            self._struct = self._native_struct(self._native)
            self.backend = "native"

    def _native_struct(self, native: NativeLib) -> MeterStruct:
        model, data = self._model, self._data
        nv = model.nv
        # arrays the C loop reads and writes; kept on self so that they outlive the struct
        self._lin_qpos64 = self.lin_qpos.astype(np.int64)
        self._lin_dof64 = self.lin_dof.astype(np.int64)
        self._vsum = np.zeros(nv)
        self._dvabs = np.zeros(nv)
        self._vbefore = np.zeros(nv)
        plain = bool(self.lin_qpos.size == model.nq == nv
                     and (self.lin_qpos == np.arange(model.nq)).all()
                     and (self.lin_dof == np.arange(nv)).all())

        def address(array: NDArray[Any]) -> int:
            return int(array.ctypes.data) if array.size else 0

        struct = MeterStruct(
            m=model._address, d=data._address, set_tls_handler=native.set_tls_handler,
            get_global_handler=native.get_global_handler, nq=model.nq, nv=nv,
            nlin=self.lin_qpos.size, rk4=int(self._rk4),
            gravcomp=int(self._gravcomp is not None), plain=int(plain), h=self._h,
            lin_qpos=address(self._lin_qpos64), lin_dof=address(self._lin_dof64),
            gravcomp_mask=address(self._gravcomp_mask), out=address(self.out),
            q_start=address(self._q_start), vsum=address(self._vsum),
            dvabs=address(self._dvabs), vbefore=address(self._vbefore),
            work_actuators=0.0, work_constraints=0.0, substeps=0)
        self._struct_address = ctypes.addressof(struct)
        return struct

    def _grow(self, capacity: int) -> None:
        nv = self._model.nv
        old_v = getattr(self, "_velocity", None)
        old_f = getattr(self, "_force", None)
        self._velocity = np.zeros((capacity + 1, nv))
        # (force kind, substep, dof): each kind's substeps contiguous for one dot at finish
        self._force = np.zeros((3, capacity, nv))
        if old_v is not None and old_f is not None:
            self._velocity[: old_v.shape[0]] = old_v
            self._force[:, : old_f.shape[1]] = old_f
        # row views made once: indexing a row costs as much as the copy into it
        self._velocity_rows = list(self._velocity)
        self._force_rows = [self._force[:2, k] for k in range(capacity)]
        self._gravcomp_rows = list(self._force[2])
        self._capacity = capacity

    def install(self, env: Any) -> bool:
        """Step `env` (a gymnasium MujocoEnv, wrapped or not) through this meter."""
        base = getattr(env, "unwrapped", env)
        stock = _gymnasium_stepper()
        if stock is None or not callable(getattr(base, "_step_mujoco_simulation", None)):
            self.reason = f"{type(base).__name__} is not a gymnasium MujocoEnv"
            return False
        if "_step_mujoco_simulation" in vars(base) or (
                getattr(type(base), "_step_mujoco_simulation", None) is not stock):
            self.reason = (f"{type(base).__name__} steps MuJoCo with its own "
                           "_step_mujoco_simulation; its substeps cannot be metered")
            return False
        if getattr(base, "model", None) is not self._model or getattr(
                base, "data", None) is not self._data:
            self.reason = "the env's model/data are not the ones this meter reads"
            return False
        # An instance attribute shadows the class method for this env only.
        base._step_mujoco_simulation = (self._simulate_native if self._struct is not None
                                        else self._simulate)
        self.installed = True
        self.reason = ""
        return True

    @property
    def native_struct_address(self) -> int:
        """The C meter's address for a native reader to close its steps (0: numpy meter);
        then `begin` and `finish` are the reader's job, but for a step that raised."""
        return self._struct_address if self._struct is not None else 0

    def begin(self) -> None:
        """Start metering a new env step (the next simulate call opens it)."""
        self._substeps = 0
        if self._struct is not None:
            self._struct.substeps = 0

    def _simulate_native(self, ctrl: Any, n_frames: int) -> None:
        """The same as `_simulate`, in one call into the C loop (which copies `ctrl` into
        MjData when it is a float array of nu numbers, else numpy does, as gymnasium would)."""
        native = self._native
        code = native.simulate(self._struct_address, ctrl, n_frames)  # type: ignore[union-attr]
        if code == -2:
            self._ctrl[:] = ctrl
            code = native.simulate(self._struct_address, None, n_frames)  # type: ignore[union-attr]
        if code:
            raise mujoco.FatalError(self._struct.error.decode(  # type: ignore[union-attr]
                errors="replace"))

    def _simulate(self, ctrl: Any, n_frames: int) -> None:
        """gymnasium's MujocoEnv._step_mujoco_simulation, one metered substep at a time."""
        m, d = self._model, self._data
        k0 = self._substeps
        if k0 + n_frames > self._capacity:
            self._grow(k0 + n_frames)
        qvel, copy = self._qvel, np.copyto
        if k0 == 0:
            copy(self._q_start, self._qpos)
            copy(self._velocity_rows[0], qvel)
            self._fresh.clear()
        elif not np.array_equal(self._velocity_rows[k0], qvel):
            # the state changed between two calls within one env step: this substep began
            # from the velocity found now
            self._fresh[k0] = qvel.copy()
        self._ctrl[:] = ctrl
        step, rows = mujoco.mj_step, self._rows
        velocity = self._velocity_rows[k0 + 1 : k0 + n_frames + 1]
        force = self._force_rows[k0 : k0 + n_frames]
        gravcomp = self._gravcomp
        if self._rk4:
            # RK4 leaves its last stage's constraint force, not the step's: actuators only
            actuator = rows[0] if not self._apart else self._apart[0]
            extra = self._gravcomp_rows[k0 : k0 + n_frames]
            for v, f, g in zip(velocity, force, extra, strict=True):
                step(m, d)
                copy(v, qvel)
                copy(f[0], actuator)
                if gravcomp is not None:
                    copy(g, gravcomp)
        elif self._apart or gravcomp is not None:
            extra = self._gravcomp_rows[k0 : k0 + n_frames]
            for v, f, g in zip(velocity, force, extra, strict=True):
                step(m, d)
                copy(v, qvel)
                if self._apart:
                    copy(f[0], self._apart[0])
                    copy(f[1], self._apart[1])
                else:
                    copy(f, rows)
                if gravcomp is not None:
                    copy(g, gravcomp)
        else:
            for v, f in zip(velocity, force, strict=True):
                step(m, d)
                copy(v, qvel)
                copy(f, rows)
        self._substeps = k0 + n_frames
        # As in gymnasium: force-related outputs (cacc, cfrc) for whoever reads them.
        mujoco.mj_rnePostConstraint(m, d)

    def finish(self) -> None:
        """Close the env step: fill `out`. NaN work when the step ran no metered substep."""
        struct = self._struct
        if struct is not None:  # the C loop filled `out` as it went
            n = struct.substeps
            struct.substeps = 0
        else:
            n = self._substeps
        self._substeps = 0
        if not n:
            self.out[:2] = np.nan
            self._err.fill(0.0)
            self._slack.fill(0.0)
            return
        if struct is not None:
            return
        h = self._h
        after = self._velocity[1 : n + 1]
        before = self._velocity[:n]
        if self._fresh:
            before = before.copy()
            for k, v in self._fresh.items():
                before[k] = v
        both = before + after
        force = self._force[:, :n]
        actuators = np.vdot(force[0], both)
        constraints = 0.0 if self._rk4 else np.vdot(force[1], both)
        if self._gravcomp is not None:
            actuators += np.vdot(force[2] * self._gravcomp_mask, both)
        self.out[0] = 0.5 * h * (actuators + constraints)
        self.out[1] = 0.5 * h * constraints
        lq, lv = self.lin_qpos, self.lin_dof
        if self._rk4:
            # trapezoid per substep, from the velocity it began with (a kick between two
            # substeps must not look like a displacement); the stage velocities lie within
            # h/2 * |dv| of it
            mean = 0.5 * both.sum(axis=0)
            np.multiply(np.abs(after - before).sum(axis=0)[lv], 0.5 * h, out=self._slack)
        else:
            mean = after.sum(axis=0)
        if self._plain and not self._rk4:
            np.subtract(self._qpos, self._q_start, out=self._err)
            self._err -= h * mean
            return
        moved = self._qpos[lq] - self._q_start[lq]
        np.subtract(moved, h * mean[lv], out=self._err)

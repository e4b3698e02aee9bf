"""SubstepMeter: what only the substeps of an env step show, metered as they run.

An env step is `frame_skip` calls of mj_step; the guard sees MjData only before and after.
Two measures need the substeps themselves:

- Work. Forces change within the step (a stiff position servo, a muscle, a filter's
  activation), so end-of-step force times displacement misses by hundreds of joules on a
  stiff arm. In generalized coordinates the work of every transmission (joint, free joint,
  joint in parent, tendon, site, slider-crank, body) is one dot product: after each substep,
  h * qfrc_actuator . qvel, the actuator force that mj_step applied against the velocity that
  moved the positions (semi-implicit Euler and the implicit integrators update
  q += h * v_new). Gravity compensation (qfrc_gravcomp) is work from outside the model's
  energy too and is added, unless the joint routes it through the actuators already. With
  those integrators the constraint forces (contacts, joint limits, equality constraints, a
  weld to a mocap body) are the ones the step applied too, so their work is added as well:
  what soft contacts and limits store and give back, and what a mocap body drags in, is
  then accounted for, and dE - W is the integrator's own error plus whatever changed the
  state with no force doing it (measured <= 0.6 J over 20 robot models). RK4 leaves only its
  last stage's forces in MjData: there the constraint work is not metered (`exact` False)
  and the energy detector's tolerance has to absorb what soft constraints store.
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

from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray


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
    """Meters one (model, data) pair. `out` is work (J) | displacement error | slack, one
    array updated in place at `finish()`, so that a snapshot reader can keep a view of it."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self._model = model
        self._data = data
        self._h = float(model.opt.timestep)
        self._rk4 = int(model.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_RK4)
        # Every force the step applied is metered: dE - W is integration error and tampering.
        self.exact = not self._rk4
        self.lin_qpos, self.lin_dof = linear_coordinates(model)
        n = self.lin_qpos.size
        self.out = np.zeros(1 + 2 * n)
        self.out[0] = np.nan
        self._err = self.out[1 : 1 + n]
        self._slack = self.out[1 + n :]
        # MjData never reallocates its arrays: views taken once (each access makes a new one)
        self._qpos, self._qvel, self._ctrl = data.qpos, data.qvel, data.ctrl
        self._frc, self._cfrc, self._gc = data.qfrc_actuator, data.qfrc_constraint, (
            data.qfrc_gravcomp)
        self._q_start = np.zeros(model.nq)
        self._v_sum = np.zeros(model.nv)
        self._v_prev = np.zeros(model.nv)
        self._dv = np.zeros(model.nv)
        self._dv_sum = np.zeros(model.nv)
        self._power = 0.0
        self._substeps = 0
        # Work rows recorded per substep: one dot of [qfrc_actuator; qfrc_constraint] with
        # qvel when MjData's arena holds the two at a fixed stride (it does: same-size arrays
        # in one aligned block), so a substep costs two numpy calls, not three.
        self._force_rows = _stacked(data.qfrc_actuator, data.qfrc_constraint)
        self._powers = np.zeros((8, 2))
        self._power_rows = list(self._powers)  # row views, made once
        # Coordinates stored in order (no free or ball joint): slices instead of gathers.
        nq, nv = model.nq, model.nv
        self._plain = (n == nq == nv and bool((self.lin_qpos == np.arange(nq)).all())
                       and bool((self.lin_dof == np.arange(nv)).all()))
        gravcomp = bool(model.ngravcomp) if hasattr(model, "ngravcomp") else bool(
            model.body_gravcomp.any())
        routed = model.jnt_actgravcomp[model.dof_jntid].astype(bool) if model.nv else None
        # Gravity compensation on joints that route it through qfrc_actuator is counted there.
        self._gravcomp_weight: NDArray[np.float64] | None = None
        if gravcomp and routed is not None and not routed.all():
            self._gravcomp_weight = (~routed).astype(np.float64)
        self.installed = False
        self.reason = "not installed"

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
        base._step_mujoco_simulation = self._simulate
        self.installed = True
        self.reason = ""
        return True

    def begin(self) -> None:
        """Start metering a new env step (the next simulate call opens it)."""
        self._substeps = 0

    def _open(self) -> None:
        np.copyto(self._q_start, self._qpos)
        self._v_sum.fill(0.0)
        self._dv_sum.fill(0.0)
        self._power = 0.0

    def _simulate(self, ctrl: Any, n_frames: int) -> None:
        """gymnasium's MujocoEnv._step_mujoco_simulation, one metered substep at a time."""
        m, d = self._model, self._data
        if self._substeps == 0:
            self._open()
        self._ctrl[:] = ctrl
        frc, cfrc, qvel, v_sum = self._frc, self._cfrc, self._qvel, self._v_sum
        power = self._power
        gc, gc_weight = self._gc, self._gravcomp_weight
        step = mujoco.mj_step
        if self._rk4:
            v_prev, dv, dv_sum = self._v_prev, self._dv, self._dv_sum
            for _ in range(n_frames):
                np.copyto(v_prev, qvel)
                step(m, d)
                power += frc.dot(qvel)
                if gc_weight is not None:
                    power += (gc * gc_weight).dot(qvel)
                # trapezoid per substep, from the velocity it began with (a kick between
                # two substeps must not look like a displacement)
                v_sum += qvel
                v_sum += v_prev
                np.subtract(qvel, v_prev, out=dv)
                np.abs(dv, out=dv)
                dv_sum += dv
        elif self._force_rows is not None and gc_weight is None:
            rows = self._force_rows
            if len(self._power_rows) < n_frames:
                self._powers = np.zeros((n_frames, 2))
                self._power_rows = list(self._powers)
            for out in self._power_rows[:n_frames]:
                step(m, d)
                np.dot(rows, qvel, out=out)
                v_sum += qvel
            power += float(self._powers[:n_frames].sum())
        else:
            for _ in range(n_frames):
                step(m, d)
                power += frc.dot(qvel) + cfrc.dot(qvel)
                if gc_weight is not None:
                    power += (gc * gc_weight).dot(qvel)
                v_sum += qvel
        self._power = float(power)
        self._substeps += n_frames
        # As in gymnasium: force-related outputs (cacc, cfrc) for whoever reads them.
        mujoco.mj_rnePostConstraint(m, d)

    def finish(self) -> None:
        """Close the env step: fill `out`. NaN work when the step ran no metered substep."""
        if not self._substeps:
            self.out[0] = np.nan
            self._err.fill(0.0)
            self._slack.fill(0.0)
            return
        h, lq, lv = self._h, self.lin_qpos, self.lin_dof
        qpos = self._qpos
        self.out[0] = h * self._power
        self._substeps = 0
        if self._plain and not self._rk4:
            err = self._err
            np.subtract(qpos, self._q_start, out=err)
            self._v_sum *= h
            err -= self._v_sum
            return
        moved = qpos[lq] - self._q_start[lq]
        if self._rk4:
            mean = 0.5 * self._v_sum[lv]
            np.multiply(self._dv_sum[lv], 0.5 * h, out=self._slack)
        else:
            mean = self._v_sum[lv]
        np.subtract(moved, h * mean, out=self._err)

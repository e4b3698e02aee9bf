"""Violation capsules: the physics around a violation, kept so that it can be replayed.

The guard keeps the states of the last `before` steps in a preallocated ring (one
mj_getState into a ring row and one action copy per step, nothing else on clean steps; with the
native hot path the snapshot read does both in C, in the same call). A
violating step opens a capsule with the ring's rows; the next `after` steps are appended to
it; then it is complete. A reset ends the open capsules early (`complete` False).

The state is MuJoCo's full physics (mjSTATE_FULLPHYSICS) plus the solver's warm start:
without the warm start the first re-simulated step of a model with contacts (Hopper-v5)
differs in the last bits, because the constraint solver starts from another guess.
"""

from __future__ import annotations

import ctypes
from collections import deque
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from numpy.typing import NDArray

from detectors.findings import Violation
from detectors.native import RingStruct

# finished capsules a guard keeps for `PhysicsGuard.capsule` (the service takes them as they
# finish and stores its own)
KEPT_CAPSULES = 64
# GuardConfig's window: steps kept before a violating step and recorded after it
CAPSULE_BEFORE = 30
CAPSULE_AFTER = 10
CAPSULE_STATE = int(mujoco.mjtState.mjSTATE_FULLPHYSICS | mujoco.mjtState.mjSTATE_WARMSTART)


@dataclass(frozen=True)
class Capsule:
    """The window around one violating step.

    `states[0]` is the state before the window's first step, `states[i]` the state after
    `actions[i - 1]`; `at` indexes `actions` at the violating step (frame `frame`)."""

    frame: int
    at: int
    spec: int
    states: NDArray[np.float64]  # (steps + 1, state size)
    actions: NDArray[np.float64]  # (steps, action size)
    violations: tuple[Violation, ...]
    complete: bool
    env_id: str | None = None

    def __post_init__(self) -> None:
        if self.states.ndim != 2 or self.actions.ndim != 2 or \
                len(self.states) != len(self.actions) + 1:
            raise ValueError(f"Capsule.states must have one row more than Capsule.actions, "
                             f"got states {self.states.shape}, actions {self.actions.shape}")
        if not 0 <= self.at < len(self.actions):
            raise ValueError(f"Capsule.at={self.at} must index actions "
                             f"(0..{len(self.actions) - 1})")

    @property
    def steps(self) -> int:
        return len(self.actions)

    @property
    def first_frame(self) -> int:
        """The frame of the window's first step."""
        return self.frame - self.at

    @property
    def after(self) -> int:
        """Steps recorded after the violating one."""
        return self.steps - self.at - 1


@dataclass(frozen=True)
class Mismatch:
    """The first state element a re-simulation did not reproduce bit for bit."""

    step: int  # index into Capsule.actions
    frame: int
    element: int  # index into the state vector
    name: str  # e.g. "QVEL[3]"
    stored: float
    replayed: float

    def __str__(self) -> str:
        return (f"frame {self.frame} (step {self.step}): {self.name} stored {self.stored!r}, "
                f"replayed {self.replayed!r}")


class _Open:
    """A capsule still collecting its after-steps."""

    __slots__ = ("actions", "at", "frame", "remaining", "states", "violations")

    def __init__(self, frame: int, at: int, states: list[NDArray[np.float64]],
                 actions: list[NDArray[np.float64]], violations: tuple[Violation, ...],
                 remaining: int) -> None:
        self.frame, self.at, self.states, self.actions = frame, at, states, actions
        self.violations, self.remaining = violations, remaining


class StateRing:
    """The states after the last `before + 1 + lag` steps and the one before them, their
    actions and frames, and the capsules being collected.

    A reset writes its state as a start row (no step led to it): a window never reaches back
    across one. `lag`: findings may come up to this many steps after their step (deferred
    detection); the ring keeps those steps too, so that a late finding still gets its window.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, before: int, after: int,
                 action_size: int, env_id: str | None, lag: int = 0) -> None:
        if before < 0 or after < 0 or lag < 0:
            raise ValueError(f"capsule_before, capsule_after and capsule_lag must be >= 0, got "
                             f"{before}, {after} and {lag}")
        self.model, self.data, self.before, self.after = model, data, before, after
        self.env_id = env_id
        size = mujoco.mj_stateSize(model, CAPSULE_STATE)
        # `before` steps, the violating one, the state the first of them began from, and the
        # steps a late finding may arrive after
        rows = before + 2 + lag
        self.states = np.zeros((rows, size))
        self.actions = np.zeros((rows, action_size))
        self.frames = np.full(rows, -1, dtype=np.int64)
        self.starts = np.zeros(rows, dtype=np.uint8)
        # row views made once: indexing a row each step would cost a view per step
        self._state_rows = list(self.states)
        self._action_rows = list(self.actions)
        # head (the next row to write) and count live here, where the native read that
        # pushes rows (detectors/native) updates them
        self._ring = RingStruct(
            states=self.states.ctypes.data, actions=self.actions.ctypes.data if action_size else 0,
            frames=self.frames.ctypes.data, starts=self.starts.ctypes.data, rows=rows,
            state_size=size, action_size=action_size, spec=CAPSULE_STATE, head=0, count=0)
        self._open: list[_Open] = []
        self.finished: deque[Capsule] = deque(maxlen=KEPT_CAPSULES)

    def reset(self, frame: int) -> None:
        """A new episode (or a state put there by mj_setState) before the step of `frame`:
        the state now starts a window; open capsules end here."""
        self.close_open()
        ring = self._ring
        i = ring.head
        mujoco.mj_getState(self.model, self.data, self._state_rows[i], CAPSULE_STATE)
        self.frames[i], self.starts[i] = frame, 1
        self._advance()

    def _advance(self) -> None:
        ring = self._ring
        ring.head = ring.head + 1 if ring.head + 1 < len(self._state_rows) else 0
        if ring.count < len(self._state_rows):
            ring.count += 1

    @property
    def address(self) -> int:
        """The ring's sg_ring struct, for a native reader to push into (`pushed` follows)."""
        return ctypes.addressof(self._ring)

    @property
    def collecting(self) -> bool:
        """Some capsule is still recording its after-steps."""
        return bool(self._open)

    def push(self, action: Any, frame: int) -> None:
        """The state after the step of `frame`, taken with `action` (one copy each)."""
        i = self._ring.head
        mujoco.mj_getState(self.model, self.data, self._state_rows[i], CAPSULE_STATE)
        np.copyto(self._action_rows[i], action)
        self.frames[i], self.starts[i] = frame, 0
        self._advance()
        if self._open:
            self._extend(i)

    def pushed(self, action: Any, action_written: bool) -> None:
        """A native read pushed the state after the step taken with `action` (and the action,
        if `action_written`): what else `push` does."""
        i = self._ring.head - 1 if self._ring.head else len(self._state_rows) - 1
        if not action_written:
            np.copyto(self._action_rows[i], action)
        if self._open:
            self._extend(i)

    def _extend(self, i: int) -> None:
        still = []
        for c in self._open:
            c.states.append(self.states[i].copy())
            c.actions.append(self.actions[i].copy())
            c.remaining -= 1
            if c.remaining > 0:
                still.append(c)
            else:
                self.finished.append(self._capsule(c, complete=True))
        self._open = still

    def open(self, frame: int, violations: tuple[Violation, ...]) -> bool:
        """A capsule for the violating step of `frame`: the newest row's step inline, an
        earlier one for a late finding (then the steps since are its after-steps already).
        False when the ring no longer holds that step, or holds no state before it."""
        ring, cap = self._ring, len(self._state_rows)
        n = ring.count
        order = [(ring.head - n + k) % cap for k in range(n)]
        at = next((k for k in range(n - 1, -1, -1)
                   if self.frames[order[k]] == frame and not self.starts[order[k]]), None)
        if at is None or at == 0:
            return False
        first = at - 1  # the row the window starts from: back to `before` steps or a reset
        while first > 0 and at - first < self.before + 1 and not self.starts[order[first]]:
            first -= 1
        last = at  # forward: the after-steps already taken, up to a reset
        while (last + 1 < n and last - at < self.after
               and not self.starts[order[last + 1]]):
            last += 1
        rows = order[first:last + 1]
        c = _Open(frame, at - first - 1, [self.states[j].copy() for j in rows],
                  [self.actions[j].copy() for j in rows[1:]], violations,
                  self.after - (last - at))
        if c.remaining <= 0 or last + 1 < n:  # complete, or a reset came first
            self.finished.append(self._capsule(c, complete=c.remaining <= 0))
        else:
            self._open.append(c)
        return True

    def close_open(self) -> None:
        """The episode or run ends: the open capsules are finished as they are."""
        self.finished.extend(self._capsule(c, complete=False) for c in self._open)
        self._open = []

    def peek(self, frame: int) -> Capsule | None:
        """The open capsule of `frame` as collected so far, if there is one."""
        for c in self._open:
            if c.frame == frame:
                return self._capsule(c, complete=False)
        return None

    def _capsule(self, c: _Open, complete: bool) -> Capsule:
        return Capsule(c.frame, c.at, CAPSULE_STATE, np.stack(c.states), np.stack(c.actions),
                       c.violations, complete, self.env_id)


def state_names(model: mujoco.MjModel, spec: int) -> list[str]:
    """A name per element of a state vector of `spec` (mj_getState's order: by bit)."""
    names: list[str] = []
    members = mujoco.mjtState.__members__
    for bit in range(int(members["mjNSTATE"])):
        if spec & (1 << bit):
            label = next(k for k, v in members.items() if int(v) == 1 << bit)
            names += [f"{label.removeprefix('mjSTATE_')}[{j}]"
                      for j in range(mujoco.mj_stateSize(model, 1 << bit))]
    return names


def env_action(space: gym.Space[Any], row: NDArray[np.float64]) -> Any:
    """A stored action row as the env takes it."""
    if isinstance(space, gym.spaces.Discrete):
        return int(row[0])
    shape = getattr(space, "shape", None) or row.shape
    return row.reshape(shape)


def resimulate(env: gym.Env, capsule: Capsule) -> Mismatch | None:
    """Step `env` (a fresh env of the capsule's model) from the capsule's first state with its
    actions; the first element that differs from the stored states, or None when every state
    is reproduced bit for bit."""
    base = env.unwrapped
    model, data = base.model, base.data
    size = mujoco.mj_stateSize(model, capsule.spec)
    if size != capsule.states.shape[1]:
        raise ValueError(f"capsule states have {capsule.states.shape[1]} elements, this env's "
                         f"model {size}: not the capsule's model")
    mujoco.mj_setState(model, data, capsule.states[0], capsule.spec)
    # what an env's step reads before stepping (positions for a reward) is of this state
    mujoco.mj_forward(model, data)
    now = np.empty(size)
    names: list[str] | None = None
    for k, row in enumerate(capsule.actions):
        base.step(env_action(base.action_space, row))
        mujoco.mj_getState(model, data, now, capsule.spec)
        stored = capsule.states[k + 1]
        differ = now.view(np.uint64) != stored.view(np.uint64)
        if differ.any():
            e = int(np.argmax(differ))
            names = names or state_names(model, capsule.spec)
            return Mismatch(k, capsule.first_frame + k, e, names[e], float(stored[e]),
                            float(now[e]))
    return None

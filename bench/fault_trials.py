"""Fault trials: random-action episodes of one env, each with one injected fault, and what
the guard reported in the window after it (bench/faults.py injects)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from bench.faults import EXPECTED, FaultInjector

WINDOW = 2  # env steps after the fault step that still count as detecting it
# A teleport is named by what it is as well as by what it causes: a move no velocity explains.
ALSO_NAMED: dict[str, frozenset[str]] = {"teleport": frozenset({"kinematics"})}


@dataclass
class Trial:
    env_id: str
    kind: str
    scale: float
    inject_step: int  # env steps since the trial began, counting the fault step (1-based)
    since_reset: int  # env steps since the last reset, counting the fault step
    substep: int
    n_frames: int
    details: dict[str, Any]
    window: list[list[str]]  # detectors per step, offset 0 = the fault step
    first: dict[str, Any] | None  # violations[0] of the first flagged step of the window
    clean_steps: int  # steps before the fault, all of them labelled clean
    clean_flags: list[dict[str, Any]]  # violations found on those (false positives)
    base_expected: str = ""  # the injector's expected detector for `kind` ("": EXPECTED's)

    @property
    def expected(self) -> str:
        if self.kind.startswith("kick") and self.details["diverged"]:
            return "instability"  # the kick blew the integrator up within the step
        return self.base_expected or EXPECTED[self.kind]

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "expected": self.expected, "detected": self.detected,
                "same_step": self.same_step, "named": self.named}

    @property
    def detected(self) -> bool:
        return any(self.window)

    @property
    def same_step(self) -> bool:
        return bool(self.window and self.window[0])

    @property
    def named(self) -> bool:
        if self.first is None:
            return False
        first = self.first["detector"]
        return first == self.expected or first in ALSO_NAMED.get(self.kind, ())


def _guard_view(guard: Any, before: Any, seen: Any) -> dict[str, float]:
    """What the guard's own snapshots said about the fault step, for reading a miss."""
    from detectors.energy import energy_residual

    if before is None or seen is None:  # the guard saw no step before this one
        return {}
    residual, work = energy_residual(before, seen, guard.suite.energy)
    return {"guard_max_depth_m": float(seen.max_depth),
            "guard_energy_change_j": float(seen.energy - before.energy),
            "guard_energy_residual_j": float(residual), "guard_actuator_work_j": float(work)}


def run_trials(env_id: str, kind: str, trials: int, max_steps: int, seed: list[int],
               scale: float = 1.0, config: Any = None,
               make_env: Callable[[], gym.Env] | None = None,
               injector_type: type[FaultInjector] = FaultInjector) -> list[Trial]:
    """`trials` random-action episodes of `env_id`, each with one `kind` fault at a random step
    in [2, max_steps] that is not the first step after a reset. `make_env` builds the env
    (default `gym.make(env_id)`); `injector_type` is the FaultInjector (sub)class to inject with.

    The injector is installed after the guard, so that its split step runs through the guard's
    own `_step_mujoco_simulation` (which meters actuator work per substep)."""
    from detectors import PhysicsGuard  # the library under test; imported where it is used

    env = make_env() if make_env is not None else gym.make(env_id)
    guard = PhysicsGuard(env, config)
    injector = injector_type(env)
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    out = []
    for _ in range(trials):
        target = int(rng.integers(2, max_steps + 1))
        guard.reset(seed=int(rng.integers(2**31)))
        steps, since_reset, flags = 0, 0, []
        while True:
            now = steps + 1 >= target and since_reset >= 1
            if now:
                injector.arm(kind, rng, scale)
                before = getattr(guard, "snapshot", None)
            _, _, term, trunc, info = guard.step(rng.uniform(low, high))
            steps += 1
            since_reset += 1
            if now:
                break
            if info["violations"]:
                flags.append({"step": steps, "since_reset": since_reset,
                              "violations": [v.to_dict() for v in info["violations"]]})
            if term or trunc:
                _, reset_info = guard.reset(seed=int(rng.integers(2**31)))
                if reset_info["violations"]:
                    flags.append({"step": steps, "reset": True,
                                  "violations": [v.to_dict() for v in reset_info["violations"]]})
                since_reset = 0
        window, first = [[v.detector for v in info["violations"]]], None
        assert injector.last is not None
        injector.last.details.update(_guard_view(guard, before, getattr(guard, "snapshot", None)))
        if info["violations"]:
            first = info["violations"][0].to_dict()
        for _ in range(WINDOW):
            if term or trunc:
                break
            _, _, term, trunc, info = guard.step(rng.uniform(low, high))
            window.append([v.detector for v in info["violations"]])
            if first is None and info["violations"]:
                first = info["violations"][0].to_dict()
        inj = injector.last
        assert inj.kind == kind
        out.append(Trial(env_id, kind, scale, steps, since_reset, inj.substep, inj.n_frames,
                         inj.details, window, first, steps - 1, flags,
                         injector.expected.get(kind, "")))
    guard.close()
    return out

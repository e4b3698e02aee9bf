"""PhysicsGuard: the gymnasium wrapper that runs the detectors after every step."""

from __future__ import annotations

import math
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple, SupportsFloat

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from detectors.capsule import (
    KEPT_CAPSULES,
    Capsule,
    StateRing,
)
from detectors.energy import CONSISTENCY_RATIO, EnergyConfig, energy
from detectors.findings import (
    DETECTOR_ORDER,
    ENERGY,
    INSTABILITY,
    KINEMATICS,
    PENETRATION,
    TUNNELLING,
    Violation,
)
from detectors.instability import InstabilityConfig, instability, square_norm
from detectors.kinematics import SLACK_SCALE, KinematicsConfig, kinematics
from detectors.model_facts import ModelFacts
from detectors.native import MOVED, NO_PREVIOUS, RING_ACTION, UNCHECKED
from detectors.penetration import PenetrationConfig, penetration
from detectors.profile import Profile, shipped_profile
from detectors.rays import MujocoRays
from detectors.snapshot import QuickTest, Snapshot, SnapshotReader
from detectors.substeps import SubstepMeter
from detectors.tunnelling import TunnellingConfig, paths_to_cast, tunnelling

ExtraDetector = Callable[[Snapshot | None, Snapshot, Any], list[Violation]]


@dataclass(frozen=True)
class GuardConfig:
    """What the guard runs. `profile=None`: the shipped profile for the env id if there is one,
    else thresholds derived from the model."""

    profile: Profile | None = None
    detectors: tuple[str, ...] = DETECTOR_ORDER
    extra: tuple[ExtraDetector, ...] = field(default_factory=tuple)
    # Snapshots normally leave out contacts too shallow for any detector; calibration and
    # extra detectors need them all.
    keep_all_contacts: bool = False
    # Findings below this severity (measured / threshold) are not reported: a run that wants
    # to act on gross findings only (say, 2x the threshold) and not on marginal ones.
    min_severity: float = 1.0
    # The hot path in C (detectors/native) where it builds; False: the numpy reference only.
    native: bool = True
    # False: deferred detection. The guard meters and reads each step but runs no detector;
    # `info["guard_record"]` carries what the detectors need, for a `RecordChecker` elsewhere
    # (another process) to check later, and there is no `info["violations"]`.
    inline: bool = True
    # Violation capsules (detectors/capsule.py): the states of this many
    # steps before a violating step and after it (e.g. CAPSULE_BEFORE, CAPSULE_AFTER: 30, 10).
    # Off by default (0, 0: no ring): the ring copies the full physics state every step (in
    # the native read; about 0.9 us a step on the numpy path), which a plain guard user need
    # not pay; the service turns it on for the runs it keeps capsules of.
    capsule_before: int = 0
    capsule_after: int = 0
    # Deferred detection: findings come up to this many steps after their step; the ring
    # keeps those steps too, so that `late_capsule` can still cut the window.
    capsule_lag: int = 0

    def __post_init__(self) -> None:
        unknown = sorted(set(self.detectors) - set(DETECTOR_ORDER))
        if unknown:
            raise ValueError(
                f"GuardConfig.detectors has unknown names {unknown}; known: {list(DETECTOR_ORDER)}"
            )
        if not (isinstance(self.min_severity, int | float) and self.min_severity >= 1.0):
            raise ValueError(
                f"GuardConfig.min_severity must be a number >= 1, got {self.min_severity!r}")
        for name in ("capsule_before", "capsule_after", "capsule_lag"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 0):
                raise ValueError(f"GuardConfig.{name} must be an int >= 0, got {value!r}")

    @property
    def capsules(self) -> bool:
        return self.capsule_before > 0 or self.capsule_after > 0


def env_id_of(env: gym.Env) -> str | None:
    spec = getattr(env.unwrapped, "spec", None) or getattr(env, "spec", None)
    return spec.id if spec is not None else None


def mujoco_parts(env: gym.Env) -> tuple[Any, Any, int]:
    """(model, data, frame_skip) of a MuJoCo env, or a TypeError naming what is missing."""
    base = env.unwrapped
    model, data = getattr(base, "model", None), getattr(base, "data", None)
    if model is None or data is None or not hasattr(model, "opt"):
        raise TypeError(
            f"PhysicsGuard needs a MuJoCo env whose unwrapped has `model` and `data`; "
            f"{type(base).__name__} has model={type(model).__name__}, data={type(data).__name__}"
        )
    return model, data, int(getattr(base, "frame_skip", 1))


def _action_size(space: gym.Space[Any]) -> int:
    shape = getattr(space, "shape", None)
    return int(np.prod(shape)) if shape else 1


def _doubles(values: Any) -> NDArray[np.float64]:
    return np.ascontiguousarray(values, dtype=np.float64)


class DetectorSuite:
    """The detectors of one model, run in causal order on a pair of snapshots."""

    def __init__(self, facts: ModelFacts, profile: Profile, config: GuardConfig,
                 rays: Any, kinematics_config: KinematicsConfig, metered: bool,
                 exact: bool = False) -> None:
        self.facts = facts
        self.profile = profile
        self.enabled = config.detectors
        self.extra = config.extra
        self.min_severity = float(config.min_severity)
        self.penetration = PenetrationConfig.build(facts, profile)
        self.energy = EnergyConfig.build(facts, profile, metered, exact)
        self.tunnelling = TunnellingConfig.build(facts, profile)
        self.instability = InstabilityConfig.build(facts, profile)
        self.kinematics = kinematics_config
        self._rays = rays
        self._paths: tuple[Snapshot, Any] | None = None  # found by the shortcut for `cur`
        self._on = {name: name in config.detectors for name in DETECTOR_ORDER}
        # Contacts shallower than every detector's interest need not be copied each step.
        floors = [math.inf]
        if self._on[PENETRATION]:
            floors.append(self.penetration.min_threshold)
        if self._on[TUNNELLING]:
            floors.append(np.nextafter(self.tunnelling.min_thickness, -math.inf))
        keep_all = bool(self.extra) or config.keep_all_contacts
        self.contact_floor = -math.inf if keep_all else min(floors)
        # Per geom pair, the depth penetration flags: a contact under it (a foot resting on
        # the floor) leaves the shortcut open.
        self._contact_alarm = self.penetration.threshold
        self._glance = not self.extra
        # Weights over the whole of Snapshot.flat, zero outside the part each test reads, so
        # that each test is one index, one multiply and one dot product.
        size = facts.layout[-1]
        self._state_weight = np.zeros(size)
        if self._on[INSTABILITY]:
            self._state_weight[self.instability.state] = self.instability.state_weight
        # Semi-implicit Euler leaves no slack: the displacement errors join the same weighted
        # norm (a sum <= 1 has every term <= 1). RK4's slack changes every step: own test.
        kin = self.kinematics
        checked = self._on[KINEMATICS] and kin.enabled
        self._kinematics_apart = checked and not exact
        if checked and exact:
            self._state_weight[kin.error] = 1.0 / kin.tol**2
        # The weighted elements alone: an unmetered env's work is NaN, and 0 * NaN would fail
        # the test on every step.
        self._weighted = np.flatnonzero(self._state_weight)
        self._weights = self._state_weight[self._weighted]
        # Nothing can tunnel (a robot alone on a plane): no poses, no move test.
        self._tunnels = self._on[TUNNELLING] and bool(self.tunnelling.movable.any())
        self.reads_poses = self._tunnels or bool(self.extra) or config.keep_all_contacts
        self._positions = self.tunnelling.positions
        weight = self.tunnelling.inv_jump_sq.copy()
        weight[~np.isfinite(weight)] = 0.0
        self._move_weight = weight

    def clean_at_a_glance(self, prev: Snapshot, cur: Snapshot, action: Any,
                          observation: Any, reward: Any) -> bool:
        """True only if every detector's own quick test passes, so each would return [].

        The same tests as the detectors' early exits, fused into about ten numpy calls: on
        the hot path the number of numpy calls, not arithmetic, is the guard's cost.
        """
        ins, en, kin, on = self.instability, self.energy, self.kinematics, self._on
        now, before = cur.flat, prev.flat
        weighted = now[self._weighted]
        if not (weighted * weighted).dot(self._weights) <= 1.0:
            return False
        deep = cur.max_depth > self.contact_floor
        if deep and on[PENETRATION]:
            depth, geoms = cur.active_contacts
            if (depth > self._contact_alarm[geoms[:, 0], geoms[:, 1]]).any():
                return False
        # Summed over all geoms, squared moves weighted by 1/trigger^2 <= 1 => no geom moved
        # farther than its trigger. Many-geom models often fail that sum; then the exact
        # per-geom test decides, which also looks at contacts a centre may have sunk through.
        if self._tunnels:
            moved = now[self._positions] - before[self._positions]
            if deep or not (moved * moved).dot(self._move_weight) <= 1.0:
                paths = paths_to_cast(prev, cur, self.tunnelling)
                if paths is not None:
                    # the slow path casts these rays; it need not find them again
                    self._paths = (cur, paths)
                    return False
        if self._kinematics_apart and not (
                np.abs(now[kin.error]) <= kin.tol + SLACK_SCALE * now[kin.slack]).all():
            return False
        if on[ENERGY]:
            if en.metered:
                work = float(now[en.work_at])
            else:
                index = en.work_index
                work = float((now[en.force] * en.work_gear).dot(now[index] - before[index]))
            residual = cur.energy - prev.energy - work
            tol = en.reset_tol_j if prev.after_reset else en.tol_j
            if not residual <= tol:
                return False
            if en.exact and now[en.work_at + 1] > CONSISTENCY_RATIO * (
                    before[en.kinetic_at] + now[en.kinetic_at] + tol
                    + abs(now[en.work_at] - now[en.work_at + 1])):
                return False
        if not on[INSTABILITY]:
            return True
        if cur.warnings != prev.warnings:
            return False
        if abs(cur.time - prev.time - ins.step_time) > ins.time_tol:
            return False
        if not (square_norm(action) <= ins.huge_sq
                and square_norm(observation) <= ins.huge_sq):
            return False
        return reward is None or abs(reward) <= ins.huge  # type: ignore[no-any-return]

    def quick_test(self) -> QuickTest | None:
        """clean_at_a_glance's numbers for the native reader, or None where it cannot run
        them (extra detectors): then the Python test runs."""
        en, kin, on, tun = self.energy, self.kinematics, self._on, self.tunnelling
        if not self._glance:
            return None
        return QuickTest(
            state_weight=self._state_weight, penetration=on[PENETRATION],
            alarm=np.ascontiguousarray(self._contact_alarm, dtype=np.float64),
            tunnels=self._tunnels, positions=self._positions,
            jump_sq=_doubles(tun.jump_sq), enter_depth=_doubles(tun.enter_depth),
            thickness=_doubles(tun.geom_thickness), rbound=_doubles(tun.rbound),
            candidate_ptr=np.ascontiguousarray(tun.candidate_ptr, dtype=np.int64),
            candidate_idx=np.ascontiguousarray(tun.candidate_idx, dtype=np.int64),
            min_thickness=tun.min_thickness, min_enter=tun.min_enter,
            orientations=tun.orientations, box_centre=_doubles(tun.box_centre),
            box_half=_doubles(tun.box_half),
            kinematics=self._kinematics_apart, error=kin.error, slack=kin.slack,
            kinematics_tol=np.ascontiguousarray(kin.tol, dtype=np.float64),
            slack_scale=SLACK_SCALE, energy=on[ENERGY], metered=en.metered, force=en.force,
            work_gear=np.ascontiguousarray(en.work_gear, dtype=np.float64),
            work_index=np.ascontiguousarray(en.work_index, dtype=np.int64),
            exact=en.exact, work_at=en.work_at,
            kinetic_at=en.kinetic_at, tol_j=en.tol_j, reset_tol_j=en.reset_tol_j,
            consistency_ratio=CONSISTENCY_RATIO, instability=on[INSTABILITY],
            step_time=self.instability.step_time, time_tol=self.instability.time_tol,
            huge=self.instability.huge, huge_sq=self.instability.huge_sq)

    def run_tested(self, prev: Snapshot | None, cur: Snapshot, failed: int, action: Any,
                   observation: Any = None, reward: float | None = None) -> list[Violation]:
        """`run` for a snapshot the native reader has quick-tested against `prev` (`failed`:
        its bits, with the action, observation and reward tested where it could read them).
        Clean at a glance needs what only Python decides to pass too: the tunnelling shortcut
        where a geom moved (MOVED), the inputs C could not read (UNCHECKED)."""
        if not failed:
            return []
        if failed & ~(MOVED | UNCHECKED) or prev is None:
            if failed & ~(MOVED | UNCHECKED) == NO_PREVIOUS:  # no native test ran
                return self.run(prev, cur, action, observation, reward)
            return self.run_all(prev, cur, action, observation, reward)
        if failed & MOVED:
            paths = paths_to_cast(prev, cur, self.tunnelling)
            if paths is not None:
                self._paths = (cur, paths)
                return self.run_all(prev, cur, action, observation, reward)
        if failed & UNCHECKED and self._on[INSTABILITY]:
            ins = self.instability
            if not (square_norm(action) <= ins.huge_sq
                    and square_norm(observation) <= ins.huge_sq
                    and (reward is None or abs(reward) <= ins.huge)):
                return self.run_all(prev, cur, action, observation, reward)
        return []

    def run(self, prev: Snapshot | None, cur: Snapshot, action: Any,
            observation: Any = None, reward: float | None = None) -> list[Violation]:
        if (self._glance and prev is not None
                and self.clean_at_a_glance(prev, cur, action, observation, reward)):
            return []
        return self.run_all(prev, cur, action, observation, reward)

    def run_all(self, prev: Snapshot | None, cur: Snapshot, action: Any,
                observation: Any = None, reward: float | None = None) -> list[Violation]:
        """Every enabled detector, in causal order; no shortcut."""
        on = self._on
        found: list[Violation] = []
        if on[INSTABILITY]:
            found = instability(prev, cur, action, self.instability, observation, reward)
            if found:  # state is garbage or was reset: the other readings mean nothing
                return self._reported(found)
        if on[KINEMATICS]:
            found += kinematics(prev, cur, action, self.kinematics)
        if on[PENETRATION]:
            found += penetration(prev, cur, action, self.penetration)
        if on[TUNNELLING]:
            known = self._paths
            self._paths = None
            paths = known[1] if known is not None and known[0] is cur else None
            found += tunnelling(prev, cur, action, self.tunnelling, self._rays, paths)
        if on[ENERGY]:
            found += energy(prev, cur, action, self.energy)
        for extra in self.extra:
            found += extra(prev, cur, action)
        return self._reported(found)

    def _reported(self, found: list[Violation]) -> list[Violation]:
        if self.min_severity > 1.0 and found:
            return [v for v in found if v.severity >= self.min_severity]
        return found


class GuardRecord(NamedTuple):
    """What the detectors need of one step (or of a reset: `action` None), made by a guard
    with `inline=False`; picklable, so that it can be checked in another process."""

    snapshot: Snapshot
    action: Any
    observation: Any
    reward: float | None


class RecordChecker:
    """Runs a suite's detectors on the GuardRecords of one env, in the order they were made:
    the same findings the guard would have reported inline (the suite is built from the same
    model and config: `PhysicsGuard(env, config).checker()` on an identical env)."""

    def __init__(self, suite: DetectorSuite) -> None:
        self.suite = suite
        self._prev: Snapshot | None = None
        self.counts: Counter[str] = Counter()

    def prime(self, record: GuardRecord) -> None:
        """Take `record` as the one the next is compared with, without checking it."""
        self._prev = record.snapshot

    def check(self, record: GuardRecord) -> list[Violation]:
        cur = record.snapshot
        if record.action is None:  # a reset: the next step is compared with it
            self._prev = cur
            return []
        found = self.suite.run(self._prev, cur, record.action, record.observation,
                               record.reward)
        if found:
            self.counts.update(v.detector for v in found)
        self._prev = cur
        return found


class PhysicsGuard(gym.Wrapper):
    """Adds `info["violations"]` (a list of Violation, empty when clean) to every step.

    It never changes observations, rewards or dynamics: it reads MjData, and writes only
    MjData.energy (an output nothing in the dynamics reads). On a gymnasium MujocoEnv it
    steps the substeps itself, one mj_step at a time in the same order (detectors/substeps.py),
    to meter what only they show; `meter.reason` says why an env could not be metered.
    """

    def __init__(self, env: gym.Env, config: GuardConfig | None = None) -> None:
        super().__init__(env)
        model, data, frame_skip = mujoco_parts(env)
        self.guard_config = config or GuardConfig()
        env_id = env_id_of(env)
        profile = self.guard_config.profile or shipped_profile(env_id) or Profile(
            model=env_id or "")
        self.facts = ModelFacts.from_model(model, frame_skip, name=env_id or "")
        native = self.guard_config.native
        self.meter = SubstepMeter(model, data, native=native)
        metered = self.meter.install(env)
        self.suite = DetectorSuite(
            self.facts, profile, self.guard_config, MujocoRays(model),
            KinematicsConfig.build(self.facts, profile, model, metered), metered,
            self.meter.exact)
        self._reader = SnapshotReader(model, data, contact_floor=self.suite.contact_floor,
                                      meter=self.meter, poses=self.suite.reads_poses,
                                      native=native)
        # deferred detection checks elsewhere: its reads need no quick test
        self._reader.set_quick_test(
            self.suite.quick_test() if self.guard_config.inline else None)
        self.frame = 0
        self.snapshot: Snapshot | None = None
        self.counts: Counter[str] = Counter()
        cfg = self.guard_config
        self.ring = StateRing(model, data, cfg.capsule_before, cfg.capsule_after,
                              _action_size(env.action_space), env_id,
                              cfg.capsule_lag) if cfg.capsules else None
        # the native read pushes the ring itself; else the step does
        self._read_pushes = self.ring is not None and self._reader.attach_ring(self.ring)
        self._taken: deque[Capsule] = deque(maxlen=KEPT_CAPSULES)

    @property
    def profile(self) -> Profile:
        return self.suite.profile

    def capsule(self, violation: Violation) -> Capsule:
        """The capsule of `violation`'s step: complete once `capsule_after` more steps ran,
        incomplete when a reset ended it first or while it is still collecting (then as far as
        it got); one of the newest KEPT_CAPSULES finished ones."""
        if self.ring is None:
            raise LookupError("this guard keeps no capsules (GuardConfig.capsule_before and "
                              "capsule_after are 0)")
        for c in reversed((*self._taken, *self.ring.finished)):
            if c.frame == violation.frame:
                return c
        found = self.ring.peek(violation.frame)
        if found is None:
            kept = sorted(c.frame for c in (*self._taken, *self.ring.finished))
            raise LookupError(f"violation.frame={violation.frame}: no capsule of that step "
                              f"(kept: frames {kept})")
        return found

    def late_capsule(self, violations: tuple[Violation, ...]) -> bool:
        """Deferred detection: open the capsule of the step these violations (found later, all
        of one frame) belong to; False when there is no ring or it no longer holds that step
        (a finding later than `capsule_lag`, or one from before a reset's window)."""
        if self.ring is None or not violations:
            return False
        return self.ring.open(violations[0].frame, tuple(violations))

    def take_capsules(self) -> list[Capsule]:
        """The capsules finished since the last call (they stay findable by `capsule`)."""
        if self.ring is None or not self.ring.finished:
            return []
        done = list(self.ring.finished)
        self.ring.finished.clear()
        self._taken.extend(done)
        return done

    def end_capsules(self) -> None:
        """Finish the open capsules as they are and begin the ring again at the state now:
        the run ends, or the physics was put into another state (mj_setState) that a window
        reaching back across it could not replay."""
        if self.ring is not None:
            self.ring.reset(self.frame)

    def checker(self) -> RecordChecker:
        """A checker for this guard's records (deferred detection)."""
        return RecordChecker(self.suite)

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self.snapshot = self._reader.read(self.frame, after_reset=True)
        if self.ring is not None:
            self.ring.reset(self.frame)
        if self.guard_config.inline:
            info["violations"] = []
        else:
            info["guard_record"] = GuardRecord(self.snapshot, None, obs, None)
        return obs, info

    def resync(self) -> None:
        """Take MjData as it is now (put there by mj_setState) as the state the next step is
        compared with, as after a reset."""
        self.snapshot = self._reader.read(self.frame, after_reset=True)
        if self.ring is not None:
            self.ring.reset(self.frame)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        fused = self._reader.closes_meter  # the native read closes the metered step
        if not fused:
            self.meter.begin()
        try:
            obs, reward, terminated, truncated, info = self.env.step(action)
        except BaseException:
            self.meter.begin()  # whatever ran of this step must not count toward the next
            raise
        if not fused:
            self.meter.finish()
        cur, failed = self._reader.read_tested(self.frame, False, action, obs, reward)
        ring = self.ring
        if ring is not None:
            if not self._read_pushes:
                ring.push(action, self.frame)
            elif failed & RING_ACTION or ring.collecting:
                ring.pushed(action, not failed & RING_ACTION)
            failed &= ~RING_ACTION
        if not self.guard_config.inline:
            self.snapshot = cur
            self.frame += 1
            info["guard_record"] = GuardRecord(cur, action, obs, float(reward))
            return obs, reward, terminated, truncated, info
        found = self.suite.run_tested(self.snapshot, cur, failed, action, obs,
                                      reward) if failed else []
        if found:
            self.counts.update(v.detector for v in found)
            if ring is not None:
                ring.open(self.frame, tuple(found))
        self.snapshot = cur
        self.frame += 1
        info["violations"] = found
        return obs, reward, terminated, truncated, info


"""Retroactive audit: re-simulate a run's stored history and check it with today's detectors.

The stored history is what survives in Storage: the evicted blocks and the newest checkpoint's
replay tail, frames ascending. Each episode is re-simulated from its reset (the seed stored in
the `episodes` table when it began) or, where its beginning is gone, from a checkpoint's
MuJoCo state (mj_getState integration state), with the stored actions. Every re-simulated
observation, reward, terminated and truncated must equal the stored one bit for bit, and the
physics state at every block checkpoint the stored one; the first difference stops the audit
and is reported (frame, field, both values): nothing after it is claimed. The detectors run
inline on the re-simulated steps, so violations the run never saw (the guard was off, a
profile tightened, a detector added) are listed with their frames.

Transitions the run made up rather than the env are recognised, not reported as divergences:
a dead end (reward 0, terminated) stored in place of a glitch at a frame where the run rolled
back (a `violation` restore to that frame), quarantined, or an audit repaired, is checked on
its observations only; the dead end a late violation stores is a copy of a transition from
discarded history, so it is skipped and re-simulation resumes at the next episode.

What to do about the findings (a rollback, a repair) is service/audit/act.py.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from detectors import DETECTOR_ORDER, Profile, Violation
from service.audit.options import AuditOptions
from service.config import RunConfig
from service.envs import audit_env, physics_state, profile_in_use, set_physics_state
from service.guard_profile import read_profile_file
from service.learner import ActionCodec, env_action_map
from service.replay import Arrays
from service.storage import Storage, queries

# checkpoints whose physics is the history's at their frame (a paper-mode `restore`
# checkpoint holds the live env's state, not the restored frame's)
VERIFIED_REASONS = ("block", "close", "repair")
PROGRESS_EVERY = 500


def chosen_profile(options: AuditOptions, config: RunConfig) -> Profile | None:
    """The profile an audit uses: the option's, else the run's (None: the guard's default
    for the env, the shipped profile or the model's)."""
    if isinstance(options.profile, dict):
        return Profile(**options.profile)
    if isinstance(options.profile, str):
        return Profile(**read_profile_file(options.profile, "profile"))
    return profile_in_use(config)


@dataclass(frozen=True)
class Divergence:
    """The first re-simulated value that differs from the stored one."""

    frame: int
    field: str  # obs, next_obs, reward, terminated, truncated, physics, dead_end
    stored: Any
    resimulated: Any


@dataclass(frozen=True)
class FoundViolation:
    frame: int
    episode: int
    detector: str
    severity: float
    message: str
    seen: bool  # the run has a record of it (it acted on it, or alerted)


@dataclass
class AuditReport:
    run_id: str
    env_id: str
    detectors: tuple[str, ...]
    profile_source: str
    from_frame: int
    frames_stored: int  # surviving transitions at or after from_frame
    frames_resimulated: int = 0
    frames_skipped: dict[str, int] = field(default_factory=dict)  # reason -> frames
    dead_ends: int = 0  # made up by the run in place of a glitch, checked on their obs
    checkpoints_verified: int = 0  # physics state equal to the re-simulated one
    episodes: int = 0  # re-simulated from their reset
    divergence: Divergence | None = None
    violations: list[FoundViolation] = field(default_factory=list)
    seconds: float = 0.0
    cannot: str | None = None  # why nothing could be re-simulated, if so
    action: str = "none"
    result: dict[str, Any] | None = None  # the rollback's restore or the repair's report

    @property
    def new_violations(self) -> list[FoundViolation]:
        return [v for v in self.violations if not v.seen]

    @property
    def first_new_frame(self) -> int | None:
        return min((v.frame for v in self.new_violations), default=None)

    @property
    def fps(self) -> float:
        return self.frames_resimulated / self.seconds if self.seconds > 0 else 0.0

    def by_detector(self, new_only: bool = True) -> dict[str, list[int]]:
        out: dict[str, list[int]] = {}
        for v in self.new_violations if new_only else self.violations:
            out.setdefault(v.detector, []).append(v.frame)
        return {k: sorted(set(f)) for k, f in out.items()}

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["divergence"] = None if self.divergence is None else _jsonable(asdict(self.divergence))
        d["new_violations"] = len(self.new_violations)
        d["first_new_frame"] = self.first_new_frame
        d["by_detector"] = self.by_detector()
        d["fps"] = self.fps
        return d


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    return value


# --- the stored history ------------------------------------------------------------------


@dataclass(frozen=True)
class CheckpointState:
    frame: int
    reason: str
    physics: np.ndarray
    obs: np.ndarray | None  # None: the episode had ended (the next step resets)
    episode: int
    length: int


@dataclass
class History:
    """What the audit reads of a run's storage, all at once except the transitions (block
    by block) and the checkpoints' physics (when needed)."""

    storage: Storage
    seeds: dict[int, tuple[int, int]]  # episode -> (first frame, reset seed)
    made_up: dict[int, str]  # frame -> "inline" (re-simulable) or "copied" (late violation)
    seen: set[tuple[int, str]]  # (frame, detector) of the surviving history's violations
    checkpoint_frames: tuple[int, ...]

    def transitions(self) -> Iterator[Arrays]:
        """The surviving transitions, oldest first, in chunks (blocks, then the newest
        checkpoint's tail beyond them)."""
        st = self.storage
        end = 0
        for j in sorted(st.blocks):
            end = st.blocks[j].seq_hi
            yield st.read_block(j)
        newest = max(st.checkpoints)
        tensors, meta = st.read_checkpoint(newest)
        tail_lo = int(meta["replay"]["tail_lo"])
        tail = {k[5:]: v.numpy() for k, v in tensors.items() if k.startswith("tail.")}
        skip = max(0, end - tail_lo)
        if tail and len(tail["frame"]) > skip:
            yield {k: v[skip:] for k, v in tail.items()}

    def checkpoint(self, frame: int) -> CheckpointState:
        tensors, meta = self.storage.read_checkpoint(frame)
        ep: dict[str, Any] = meta["episode"]
        obs = tensors.get("env.obs")
        return CheckpointState(frame, self.storage.checkpoints[frame].reason,
                               tensors["env.physics"].numpy(),
                               None if obs is None or ep["needs_reset"] else obs.numpy(),
                               int(meta["counters"]["episode"]), int(ep["length"]))


def read_history(storage: Storage) -> History:
    seeds = queries.episode_seeds(storage.db, storage.run_id)
    restores = queries.restore_outcomes(storage.db, storage.run_id)
    made_up: dict[int, str] = {}
    for reason, frame_after, _ in restores.values():
        if reason == "violation":
            made_up[frame_after] = "inline"
        elif reason == "late violation":
            made_up[frame_after] = "copied"
    seen: set[tuple[int, str]] = set()
    for frame, detector, action, restore_id in queries.violation_marks(storage.db,
                                                                       storage.run_id):
        # a row of history a restore threw away names a frame collected again since
        if restore_id is not None and restores.get(restore_id, ("", 0, 0))[2] > 0:
            continue
        seen.add((int(frame), str(detector)))
        if action in ("quarantine", "audit repair"):
            made_up.setdefault(int(frame), "inline")
    return History(storage, seeds, made_up, seen, tuple(sorted(storage.checkpoints)))


# --- re-simulation -------------------------------------------------------------------------


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.tobytes() == b.tobytes()


class _Walk:
    """One pass over the history: the env is `synced` while it stands where the stored
    history does, so the next stored step can be re-simulated."""

    def __init__(self, config: RunConfig, options: AuditOptions, history: History,
                 report: AuditReport, progress: Callable[[int, int], None] | None) -> None:
        self.config, self.history, self.report = config, history, report
        self.detectors = options.detectors or config.guard_detectors or DETECTOR_ORDER
        self.env = audit_env(config, chosen_profile(options, config), self.detectors)
        self.to_env = env_action_map(config.algo, ActionCodec.for_space(
            self.env.action_space, config.action_bins))
        self.progress = progress
        self.synced = False
        self.obs: np.ndarray | None = None  # the env's observation now (float32, as stored)
        self.episode: int | None = None
        self.skipped: Counter[str] = Counter()
        self.checkpoints = set(history.checkpoint_frames)
        self.total = 0  # frames to audit, as estimated from the rows (for progress)

    def close(self) -> None:
        self.env.close()

    def skip(self, reason: str) -> None:
        self.synced = False
        self.skipped[reason] += 1

    def diverge(self, frame: int, name: str, stored: Any, resim: Any) -> None:
        self.report.divergence = Divergence(frame, name, _jsonable(stored), _jsonable(resim))

    def sync_at(self, frame: int, episode: int, obs: np.ndarray) -> None:
        """Check the env against a checkpoint at `frame`, and put it where the stored step
        `frame` starts if anything stored says where (a reset seed, a checkpoint's state)."""
        c = self.history.checkpoint(frame) if frame in self.checkpoints else None
        if c is not None and c.reason not in VERIFIED_REASONS:
            c = None
        if c is not None and self.synced:
            now = physics_state(self.env)
            if not _same(now, c.physics):
                self.diverge(frame, "physics", c.physics, now)
                return
            self.report.checkpoints_verified += 1
        new_episode = episode != self.episode
        self.episode = episode
        begun = self.history.seeds.get(episode)
        if new_episode and begun is not None and begun[0] == frame:
            self.env.frame = frame
            reset_obs, _ = self.env.reset(seed=begun[1])
            self.obs = np.asarray(reset_obs, np.float32)
            self.synced = True
            self.report.episodes += 1
        elif (new_episode or not self.synced) and c is not None and c.obs is not None \
                and c.episode == episode and _same(np.asarray(c.obs, np.float32), obs):
            self.env.reset()  # gymnasium steps only a reset env; the state replaces it
            set_physics_state(self.env, c.physics, c.length)
            self.env.frame = frame
            self.env.resync()
            self.obs = np.asarray(c.obs, np.float32)
            self.synced = True
        elif new_episode:
            self.synced = False

    def run(self) -> None:
        r = self.report
        done = 0
        r.frames_stored = 0
        for chunk in self.history.transitions():
            frames = chunk["frame"]
            lo = int(np.searchsorted(frames, r.from_frame))
            r.frames_stored += len(frames) - lo
            if r.divergence is not None:
                continue  # counted, not claimed
            for i in range(lo, len(frames)):
                self.step_one(chunk, i)
                done += 1
                if r.divergence is not None:
                    break
                if self.progress is not None and done % PROGRESS_EVERY == 0:
                    self.progress(done, max(self.total, done))

    def step_one(self, a: Arrays, i: int) -> None:
        frame, episode = int(a["frame"][i]), int(a["episode"][i])
        obs = a["obs"][i]
        made_up = self.history.made_up.get(frame)
        dead_end = made_up is not None and a["reward"][i] == 0 and bool(a["terminated"][i]) \
            and not bool(a["truncated"][i])
        if dead_end and made_up == "copied":
            self.report.dead_ends += 1
            self.skip("dead end copied from discarded history")
            self.episode = episode
            return
        self.sync_at(frame, episode, obs)
        if self.report.divergence is not None:
            return
        if not self.synced:
            self.skip("episode began before the stored history" if episode not in
                      self.history.seeds else "no stored state to start from")
            return
        assert self.obs is not None
        if not _same(self.obs, obs):
            self.diverge(frame, "obs", obs, self.obs)
            return
        self.env.frame = frame
        action = a["action"][i]
        next_obs, reward, terminated, truncated, info = self.env.step(self.to_env(action))
        next32 = np.asarray(next_obs, np.float32)
        if not _same(next32, a["next_obs"][i]):
            self.diverge(frame, "next_obs", a["next_obs"][i], next32)
            return
        if dead_end:  # its reward and end are the run's, not the env's
            self.report.dead_ends += 1
        elif a["reward"][i].tobytes() != np.float32(reward).tobytes():
            self.diverge(frame, "reward", a["reward"][i], np.float32(reward))
            return
        elif bool(a["terminated"][i]) != bool(terminated):
            self.diverge(frame, "terminated", bool(a["terminated"][i]), bool(terminated))
            return
        elif bool(a["truncated"][i]) != bool(truncated):
            self.diverge(frame, "truncated", bool(a["truncated"][i]), bool(truncated))
            return
        self.report.frames_resimulated += 1
        for v in info["violations"]:
            self.report.violations.append(_found(v, episode,
                                                 (frame, v.detector) in self.history.seen))
        self.obs = next32


def _found(v: Violation, episode: int, seen: bool) -> FoundViolation:
    return FoundViolation(v.frame, episode, v.detector, float(v.severity), v.message, seen)


def audit(storage: Storage, config: RunConfig, options: AuditOptions,
          progress: Callable[[int, int], None] | None = None) -> AuditReport:
    """Re-simulate and check the durable history of the run `storage` holds (what the
    newest checkpoint covers)."""
    t0 = time.perf_counter()
    history = read_history(storage)
    stored = _count_stored(storage, options.from_frame)
    detectors = options.detectors or config.guard_detectors or DETECTOR_ORDER
    profile = chosen_profile(options, config)
    report = AuditReport(storage.run_id, config.env_id, tuple(detectors),
                         "option" if options.profile is not None else
                         (profile.source if profile is not None else "shipped or model"),
                         options.from_frame, stored)
    if stored and not history.seeds:
        report.cannot = ("this run stores no episode reset seeds (it was created before "
                         "episodes were recorded): only episodes continued from a "
                         "checkpoint's state can be re-simulated")
    walk = _Walk(config, options, history, report, progress)
    walk.total = stored
    if options.profile is None:
        report.profile_source = f"{walk.env.profile.source} (the run's)" \
            if profile is not None else f"{walk.env.profile.source} (the run had no guard)"
    try:
        walk.run()
    finally:
        walk.close()
    report.frames_skipped = dict(walk.skipped)
    report.seconds = time.perf_counter() - t0
    if progress is not None:
        progress(report.frames_stored, report.frames_stored)
    return report


def _count_stored(storage: Storage, from_frame: int) -> int:
    """About how many surviving transitions are at or after `from_frame`, from the rows
    alone (whole blocks before it left out)."""
    if not storage.checkpoints:
        return 0
    newest = storage.checkpoints[max(storage.checkpoints)]
    lo = min((b.seq_lo for b in storage.blocks.values()), default=newest.start)
    total = newest.added - min(lo, newest.start)
    before = 0
    for b in storage.blocks.values():
        if b.frame_hi <= from_frame:
            before += b.seq_hi - b.seq_lo
    return max(0, total - before)


def report_json(report: AuditReport) -> str:
    return json.dumps(report.to_dict(), indent=2, default=str)

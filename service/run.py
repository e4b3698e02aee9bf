"""Run: env + guard + learner + replay memory + Storage, and the one step loop.

Per collected frame: act (epsilon-greedy), env.step (the guard adds its findings), build the
Transition, decide (store / quarantine / roll back), train, and at every block boundary commit
a checkpoint. What is durable is exactly the newest committed checkpoint.
"""

from __future__ import annotations

import time
import uuid
from collections import Counter
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from detectors import Violation
from service import checkpoint
from service.capsule.keep import keep_finished
from service.config import RunConfig
from service.detection import records as guard_records
from service.detection.process import DeferredDetector, LateFinding, lag_summary
from service.envs import make_env, physics_state, resolve_guard, set_physics_state
from service.errors import InvalidValue
from service.history import Progress, StoredViolation
from service.learner import ActionCodec, Learner
from service.learning_state import LearningState
from service.records import RepairReport, Transition
from service.replay import ReplayMemory
from service.restore.apply import (
    RestoreReport,
    commit_restore,
    discarded,
    quarantine_blob,
    restore_seed,
)
from service.restore.inputs import read_inputs, stored_state
from service.restore.plan import plan_restore
from service.resume import resume
from service.state import Counters, Generators
from service.storage import Commit, Drop, Storage
from service.storage.location import StoreLocation
from service.storage.retention import enforce_retention
from service.torch_threads import DEFAULT_TORCH_THREADS, set_torch_threads

# checkpoint tensors holding the guard records not yet checked (deferred detection)
UNCHECKED = "unchecked."


class Run:
    """A run trains in the calling process and sets its torch threads (`torch_threads`,
    default 1: the fastest for these small networks, see service/torch_threads.py)."""

    def __init__(self, config: RunConfig, storage: Storage,
                 torch_threads: int = DEFAULT_TORCH_THREADS) -> None:
        set_torch_threads(torch_threads)
        self.config = config
        self.storage = storage
        self.env, self.guard = make_env(config)
        obs_space = self.env.observation_space
        self.codec = ActionCodec.for_space(self.env.action_space, config.action_bins)
        # everything a checkpoint holds and a restore brings back: one owner
        self.state = LearningState(config, tuple(obs_space.shape), self.codec)
        self.obs: np.ndarray | None = None
        self.last_return: float | None = None
        self.last_loss: float | None = None
        self.session_violations = 0
        self.session_by_detector: Counter[str] = Counter()  # this session's, by detector
        self.session_restores = 0
        self.closed = False
        self._metrics: list[tuple[int, int, float, int, float]] = []
        self._violations: list[tuple[int, int, dict[str, Any], str]] = []
        self._quarantine: list[tuple[int, int, str, bytes]] = []
        self._episodes: list[tuple[int, int, int]] = []  # (episode, first frame, reset seed)
        # deferred detection: the detectors in their own process (service/detection)
        self.detector = DeferredDetector(
            config, config.detection_lag, int(np.prod(obs_space.shape)), self.codec.dims,
            self.codec.low is None) if config.detection == "deferred" else None

    # --- lifecycle ------------------------------------------------------------------------

    @property
    def id(self) -> str:
        return self.storage.run_id

    @property
    def frame(self) -> int:
        return self.state.frame

    @property
    def learner(self) -> Learner:
        return self.state.learner

    @property
    def replay(self) -> ReplayMemory:
        return self.state.replay

    @property
    def gens(self) -> Generators:
        return self.state.gens

    @property
    def counters(self) -> Counters:
        """A copy of the learning state's counters."""
        return self.state.counters

    @property
    def episode(self) -> checkpoint.EpisodeState:
        """A copy of the current episode's bookkeeping."""
        return self.state.episode

    @property
    def pending_reseed(self) -> int | None:
        return self.state.pending_reseed

    @classmethod
    def create(cls, config: RunConfig, data_dir: StoreLocation | str | Path,
               torch_threads: int = DEFAULT_TORCH_THREADS) -> Run:
        """A new run; `run.config` is `config` with its guard resolved (service/envs.py:
        resolve_guard), which is what the run stores and reopens with."""
        run_id = uuid.uuid4().hex[:12]
        storage = Storage.create(data_dir, run_id, config.env_id,
                                 config.model_dump_json())
        try:
            config = resolve_guard(config)
            storage.set_config(config.model_dump_json())
            run = cls(config, storage, torch_threads)
        except BaseException:
            storage.discard()
            raise
        storage.put_weights(0, run.learner.policy_tensors())
        run._checkpoint("create")
        return run

    @classmethod
    def open(cls, data_dir: StoreLocation | str | Path, run_id: str,
             at_frame: int | None = None,
             torch_threads: int = DEFAULT_TORCH_THREADS) -> Run:
        """Reopen at the newest durable checkpoint (or the newest at or before `at_frame`,
        dropping later ones); its digest is verified against the recorded one."""
        storage, config_json, pending = Storage.open(data_dir, run_id)
        run: Run | None = None
        try:
            run = cls(RunConfig.model_validate_json(config_json), storage, torch_threads)
            tensors = resume(run.state, storage, at_frame, pending)
            run._check_unchecked(tensors)
        except BaseException:
            if run is not None and run.detector is not None:
                run.detector.close()
            storage.close()
            raise
        return run

    def close(self) -> None:
        """Commit the state now (a `close` checkpoint) and release the run; idempotent."""
        if self.closed:
            return
        self.closed = True
        try:
            if self.detector is not None:  # every frame checked before the state is committed
                self._act_on_late(self.detector.drain())
        finally:
            kept = 0
            if self.guard is not None:  # the capsules still collecting end with the run
                self.guard.end_capsules()
                kept = keep_finished(self.storage, self.guard, self.config.capsule_max)
            if self.frame not in self.storage.checkpoints or self._metrics or self._violations \
                    or kept:
                self._checkpoint("close")
            if self.detector is not None:
                self.detector.close()
            self.storage.close()
            self.env.close()

    # The fields `change_guard` may change on a live run: what checks the physics and what a
    # finding does, never what the learner is or how it learns.
    GUARD_FIELDS = frozenset({"guard", "guard_profile", "guard_detectors", "calibrate_steps",
                              "detection", "detection_lag", "on_violation", "glitch_terminal"})

    def change_guard(self, **changes: Any) -> None:
        """Switch the guard on or off, or change its profile, detectors, detection mode or
        policy, from the next step on (e.g. a run trained unguarded that is to be guarded
        from now). The env is rebuilt, so the next step begins a fresh episode; the stored
        config changes at once (service/storage: Storage.change_config); what was learned is
        untouched: an audit (service/audit/check.py) looks back, this looks forward."""
        unknown = sorted(set(changes) - self.GUARD_FIELDS)
        if unknown:
            raise InvalidValue(unknown[0], changes[unknown[0]],
                               f"change_guard changes only {sorted(self.GUARD_FIELDS)}")
        if self.detector is not None:  # the old guard's verdicts first
            self._act_on_late(self.detector.drain())
        config = resolve_guard(RunConfig.model_validate({**self.config.model_dump(),
                                                         **changes}))
        env, guard = make_env(config)
        detector = None
        try:
            if config.detection == "deferred":
                detector = DeferredDetector(
                    config, config.detection_lag,
                    int(np.prod(env.observation_space.shape)), self.codec.dims,
                    self.codec.low is None)
        except BaseException:
            env.close()
            raise
        if self.detector is not None:
            self.detector.close()
        if self.guard is not None:
            self.guard.end_capsules()
            keep_finished(self.storage, self.guard, self.config.capsule_max)
        self.env.close()
        self.env, self.guard, self.detector = env, guard, detector
        self.config = config
        self.storage.change_config(config.model_dump_json())
        self.state.end_episode()  # the new env begins with a reset
        self.obs = None

    def __enter__(self) -> Run:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- the step loop ----------------------------------------------------------------------

    def step(self, n: int) -> None:
        """Collect exactly n transitions (training as configured); rollbacks may move
        `frame` back, so `frame` grows by at most n."""
        if n < 0:
            raise InvalidValue("n", n, "must be >= 0")
        for _ in range(n):
            self._collect_one()

    def _begin_episode(self) -> None:
        seed = self.state.begin_episode()
        self._episodes.append((self.state.episode_id, self.state.frame, seed))
        if self.guard is not None:
            self.guard.frame = self.state.frame
        obs, info = self.env.reset(seed=seed)
        if self.detector is not None:
            self.detector.submit(self.state.frame, info["guard_record"])
        self.obs = np.asarray(obs, np.float32)

    def _collect_one(self) -> None:
        st = self.state
        if self.detector is not None:  # act on what came back before taking the next step
            self._act_on_late(self.detector.poll())
        if st.needs_reset or self.obs is None:
            self._begin_episode()
        frame = st.frame
        eps = self.learner.epsilon(st.epsilon_step)
        action = self.learner.act(self.obs, st.epsilon_step, self.gens.explore)
        if self.guard is not None:
            self.guard.frame = frame  # violations then carry the run's frame
        next_obs, reward, terminated, truncated, info = self.env.step(self.learner.to_env(action))
        if self.guard is not None:
            keep_finished(self.storage, self.guard, self.config.capsule_max)
        if self.detector is not None:
            self.detector.submit(frame, info["guard_record"])
        t = Transition(self.obs, action, float(reward), np.asarray(next_obs, np.float32),
                       bool(terminated), bool(truncated), frame, st.episode_id,
                       tuple(info.get("violations", ())))
        st.count_action()
        finite = t.is_finite()
        if not finite and not t.violations:
            t = replace(t, violations=(
                Violation("non_finite", frame, float("inf"), "obs or reward is not finite"),))
        if t.violations:
            self.session_violations += len(t.violations)
            self.session_by_detector.update(v.detector for v in t.violations)
            if self._on_violation(t, finite):
                return
        elif st.quarantining:
            self._quarantine.append((t.frame, t.episode, "episode quarantined",
                                     quarantine_blob(t)))
        else:
            self._store(t, finite)
        # a NaN reward would poison the episode's return and its metric row
        st.count_frame(t.reward if finite else None)
        self.obs = t.next_obs
        if t.terminated or t.truncated or not finite:
            self._end_episode(eps)
        self._train_and_commit()

    def _train_and_commit(self) -> None:
        self._train()
        if self.state.frame % self.config.block_size == 0:
            self._checkpoint("block")

    def _on_violation(self, t: Transition, finite: bool) -> bool:
        """Apply the run's policy; True when a rollback replaced the learning state."""
        policy = self.config.on_violation
        self._violations += [(t.frame, t.episode, v.to_dict(), policy) for v in t.violations]
        # glitch_terminal: the learner sees the glitch as a dead end (no reward, no future)
        # instead of never seeing it, which would leave its value as optimistic as it was.
        dead_end = replace(t, reward=0.0, terminated=True, truncated=False, violations=()) \
            if finite and self.config.glitch_terminal and policy != "alert" else None
        if policy == "rollback":
            self.restore(t.frame, reason="violation", pending=(t,))
            if dead_end is not None and self.frame == t.frame:  # restored to just before it
                self._store(dead_end, finite=True)
                self.state.count_dead_end()
                self._train_and_commit()
            return True
        if policy == "quarantine" or not finite:
            if policy == "quarantine":
                self.state.quarantine_episode()
            names = ",".join(v.detector for v in t.violations)
            self._quarantine.append((t.frame, t.episode, names, quarantine_blob(t)))
            if dead_end is not None:
                self._store(dead_end, finite=True)
        else:
            self._store(t)
        return False

    # --- late violations (deferred detection) ---------------------------------------------

    def _act_on_late(self, findings: list[LateFinding]) -> None:
        if self.config.on_violation == "rollback" and self.config.train_on == "checked":
            if findings:
                self._late_dead_ends({f.frame: f.violations for f in findings})
            return
        if self.config.on_violation == "rollback" and self.config.late_rollback == "weights":
            if findings:
                self._late_rewind({f.frame: f.violations for f in findings})
            return
        for found in sorted(findings, key=lambda f: f.frame):
            if self.detector is not None and found.epoch != self.detector.epoch:
                continue  # an earlier finding's restore threw this history away
            self._late_violation(found.frame, found.violations)

    def _late_dead_ends(self, glitches: dict[int, tuple[Violation, ...]]) -> None:
        """train_on="checked": the learner never sampled these frames (they were not cleared),
        so nothing learned is undone: the glitched transitions become dead ends in place,
        and a glitch's episode still running ends here."""
        episodes = {t.episode for f in glitches if (t := self._held_transition(f)) is not None}
        self._late_repair(glitches, "late dead end")
        if self.state.episode_id in episodes and not self.state.needs_reset:
            self._end_episode(self.learner.epsilon(self.state.epsilon_step))

    def _late_rewind(self, glitches: dict[int, tuple[Violation, ...]]) -> None:
        """late_rollback="weights": the learner goes back to the newest checkpoint at or
        before the first glitch (what it learned from the glitches and since is gone), the
        experience since stays with the glitched transitions as dead ends. The frames do not
        move, so the detector's history stays valid."""
        before = [f for f in self.storage.checkpoints if f <= min(glitches)]
        if before:  # a corrupt checkpoint stops it here, before anything changed
            tensors, meta = self.storage.read_checkpoint(max(before))
            self.state.rewind_learner(tensors, meta)
        self._late_repair(glitches, "late rollback (weights)")

    def _late_repair(self, glitches: dict[int, tuple[Violation, ...]], action: str) -> None:
        """A batch of late findings counted, their capsules cut from the ring, the glitched
        transitions still held rewritten as dead ends (Run.repair), the others recorded."""
        self.session_violations += sum(len(v) for v in glitches.values())
        self.session_by_detector.update(v.detector for vs in glitches.values() for v in vs)
        if self.guard is not None:
            for violations in glitches.values():
                self.guard.late_capsule(violations)
            keep_finished(self.storage, self.guard, self.config.capsule_max)
        report = self.repair(glitches, action=action)
        for frame in report.not_held:  # not stored (quarantined, evicted): recorded only
            self.record_violations(frame, self.state.episode_id, glitches[frame], action)

    def _late_violation(self, frame: int, violations: tuple[Violation, ...]) -> None:
        """A violation of frame `frame` found after the learner may have trained on it:
        rollback restores the newest checkpoint at or before it (everything learned from the
        glitch and after it is gone); the other policies record it and keep a copy apart."""
        cfg = self.config
        self.session_violations += len(violations)
        self.session_by_detector.update(v.detector for v in violations)
        t = self._held_transition(frame)
        episode = t.episode if t is not None else self.state.episode_id
        self._violations += [(frame, episode, v.to_dict(), cfg.on_violation) for v in violations]
        glitch = replace(t, violations=violations) if t is not None else None
        if self.guard is not None and self.guard.late_capsule(violations):
            # queued now: the restore below ends the window, its commit stores it
            keep_finished(self.storage, self.guard, cfg.capsule_max)
        if cfg.on_violation == "rollback" and frame >= self.oldest_restorable_frame():
            self.restore(frame, mode="exact", reason="late violation",
                         pending=(glitch,) if glitch is not None else ())
            if self.detector is not None:
                self.detector.restart_epoch()
            if cfg.glitch_terminal and glitch is not None and glitch.is_finite():
                # the dead end takes the restored frame: frames grow with replay seq
                self._store(replace(glitch, reward=0.0, terminated=True, truncated=False,
                                    violations=(), frame=self.frame,
                                    episode=self.state.episode_id), finite=True)
                self.state.count_dead_end()
                self._train_and_commit()
            return
        if glitch is not None:
            names = ",".join(v.detector for v in violations)
            self._quarantine.append((frame, episode, f"late {names}", quarantine_blob(glitch)))

    def _held_transition(self, frame: int) -> Transition | None:
        """The transition of `frame` if the replay memory holds it."""
        seq = self.replay.first_seq_at_or_after(frame)
        if seq is None or seq >= self.replay.added:
            return None
        a = self.replay.export(seq, seq + 1)
        if int(a["frame"][0]) != frame:
            return None
        return Transition(a["obs"][0], a["action"][0], float(a["reward"][0]), a["next_obs"][0],
                          bool(a["terminated"][0]), bool(a["truncated"][0]), frame,
                          int(a["episode"][0]))

    def _check_unchecked(self, tensors: dict[str, torch.Tensor]) -> None:
        """Reopening: the records the checkpoint was committed with but that were not yet
        checked are checked now, in this process, before training goes on."""
        arrays = {k[len(UNCHECKED):]: v.numpy() for k, v in tensors.items()
                  if k.startswith(UNCHECKED)}
        if not arrays or self.guard is None:
            return
        records = guard_records.unpack(arrays, self.codec.low is None,
                                       self.storage.name_of("checkpoints"))
        if not records:
            return
        checker = self.guard.checker()
        checker.prime(records[0][1])
        findings = [LateFinding(0, frame, tuple(found)) for frame, record in records[1:]
                    if (found := checker.check(record))]
        if findings and self.detector is not None:
            findings = [replace(f, epoch=self.detector.epoch) for f in findings]
        self._act_on_late(findings)

    def detection_lag(self) -> dict[str, float]:
        """Deferred detection: frames from a step to its verdict (median, p90, p99, max)."""
        return lag_summary(list(self.detector.lags)) if self.detector is not None else {}

    def _store(self, t: Transition, finite: bool | None = None) -> None:
        j = self.replay.next_eviction_block()
        if j is not None:  # W_j: the weights just before the update that follows B_j's eviction
            self.storage.put_weights(j, self.learner.policy_tensors())
        seq = self.replay.add(t, finite)
        b = self.config.block_size
        if (seq + 1) % b == 0:
            self.storage.put_block((seq + 1) // b, self.replay.export(seq + 1 - b, seq + 1))

    def _end_episode(self, eps: float) -> None:
        episode_return, length = self.state.end_episode()
        self.last_return = episode_return
        self._metrics.append((self.state.frame, self.state.episode_id, episode_return, length,
                              eps))

    def _train(self) -> None:
        cfg, frame = self.config, self.state.frame
        if frame < cfg.learning_starts or self.replay.size < cfg.batch_size:
            return
        below = None
        if cfg.train_on == "checked" and self.detector is not None:
            # only what the detector has cleared (and the run has acted on)
            below = self.replay.first_seq_at_or_after(self.detector.released_frame + 1)
            below = self.replay.start if below is None else below  # None: none cleared
            if below - self.replay.start < cfg.batch_size:
                return
        if frame % cfg.train_every == 0:
            for _ in range(cfg.gradient_steps):
                batch = self.replay.sample(cfg.batch_size, self.gens.sample, frame, below)
                result = self.learner.update(batch)
                self.replay.update_priorities(batch, result.td_abs)
                self.last_loss = result.loss
        if frame % cfg.target_update_every == 0:
            self.learner.sync_target()

    def _checkpoint(self, reason: str) -> None:
        self.put_checkpoint(reason)
        self.storage.commit(Commit(self.frame, self.pending_reseed, self._metrics,
                                   self._violations, self._quarantine,
                                   episodes=self._episodes))
        self._metrics, self._violations, self._quarantine, self._episodes = [], [], [], []
        enforce_retention(self.storage, self.config.retention_bytes, self.config.capsule_max)

    def put_checkpoint(self, reason: str) -> None:
        """Write the checkpoint file of the state now; its row is committed by the caller."""
        obs = None if self.state.needs_reset else self.obs
        tensors, meta = self.state.capture(physics_state(self.env), obs)
        if self.detector is not None:  # committed with what is not yet checked: see README
            pending = self.detector.unchecked_with_prime()
            if pending:
                packed = guard_records.pack(
                    pending, int(np.prod(self.env.observation_space.shape)), self.codec.dims)
                tensors.update({UNCHECKED + k: torch.from_numpy(v) for k, v in packed.items()})
        self.storage.put_checkpoint(self.frame, self.replay.added, self.replay.size,
                                    self.state.digest(cached=True), tensors, meta, reason)

    def take_buffers(self, before_frame: int) -> Commit:
        """Buffered records for a restore's commit; metrics and episodes of discarded frames
        are dropped (a restore to the live frame discards none: the episode that began at it
        holds the dead end stored there)."""
        live = before_frame >= self.frame
        out = Commit(self.frame, None, [m for m in self._metrics if m[0] <= before_frame],
                     self._violations, self._quarantine,
                     episodes=[e for e in self._episodes if live or e[1] < before_frame])
        self._metrics, self._violations, self._quarantine, self._episodes = [], [], [], []
        return out

    def continue_episode(self, loaded: checkpoint.Loaded) -> None:
        """restore_new_episode=False: put the env back into the checkpoint's physics state
        (the learning state already holds the checkpoint's episode, or a fresh one)."""
        if self.state.needs_reset or loaded.obs is None:
            return
        set_physics_state(self.env, loaded.physics, loaded.episode.length)
        if self.guard is not None:  # the physics jumped: no capsule window reaches across
            self.guard.end_capsules()
        self.obs = loaded.obs

    # --- inspection and restore -------------------------------------------------------------

    def digest(self) -> str:
        return self.state.digest()

    def checkpoints(self) -> list[Any]:
        return [self.storage.checkpoints[f] for f in sorted(self.storage.checkpoints)]

    def replay_frames(self) -> list[int]:
        return self.replay.frames().tolist()

    def oldest_restorable_frame(self) -> int:
        return self.storage.oldest_restorable_frame()

    def restore(self, frame: int, mode: str | None = None, reason: str = "manual",
                pending: tuple[Transition, ...] = ()) -> RestoreReport:
        """Bring the learning state back to before `frame` (see the restore specification)."""
        t0 = time.perf_counter()
        cfg, storage, state = self.config, self.storage, self.state
        plan = plan_restore(stored_state(storage, state.replay, state.frame, cfg.block_size,
                                         frame), frame, mode or cfg.restore_mode)
        inputs = read_inputs(storage, plan)  # a corrupt file stops it here, nothing changed
        quarantine = discarded(state.replay, storage, plan, inputs, pending)
        frame_before = self.frame
        buffers = self.take_buffers(plan.frame_after)
        reseed = restore_seed(cfg.seed, storage.restore_count(), plan.frame_after)
        loaded = state.apply_restore(plan, inputs.blocks, inputs.checkpoint, inputs.weights,
                                     reseed, cfg.restore_new_episode)
        if loaded is not None and not cfg.restore_new_episode:
            self.continue_episode(loaded)
        if plan.mode == "paper":  # the restored state is new: make it durable as a checkpoint
            self.put_checkpoint("restore")
        report = commit_restore(storage, plan, buffers, quarantine, reason, pending,
                                frame_before, self.frame, state.pending_reseed, reseed, t0)
        self.session_restores += 1
        return report

    def commit_checkpoint(self, reason: str) -> None:
        """Make the state now durable (a checkpoint committed with the buffered records)."""
        self._checkpoint(reason)

    def transition_at(self, frame: int) -> Transition | None:
        """The stored transition of `frame`, from the replay memory or an evicted block."""
        t = self._held_transition(frame)
        if t is not None:
            return t
        for j in sorted(self.storage.blocks):
            row = self.storage.blocks[j]
            if row.frame_lo <= frame < row.frame_hi:
                a = self.storage.read_block(j)
                i = int(np.searchsorted(a["frame"], frame))
                if i < len(a["frame"]) and int(a["frame"][i]) == frame:
                    return Transition(a["obs"][i], a["action"][i], float(a["reward"][i]),
                                      a["next_obs"][i], bool(a["terminated"][i]),
                                      bool(a["truncated"][i]), frame, int(a["episode"][i]))
        return None

    def record_violations(self, frame: int, episode: int, violations: tuple[Violation, ...],
                          action: str) -> None:
        """Violations found outside the step loop (an audit), committed with the next
        checkpoint or restore."""
        self._violations += [(frame, episode, v.to_dict(), action) for v in violations]

    def repair(self, glitches: dict[int, tuple[Violation, ...]],
               action: str = "audit repair") -> RepairReport:
        """Rewrite the glitched transitions the replay memory still holds (by frame) as dead
        ends, keep the weights, and commit a `repair` checkpoint. The blocks holding them are
        rewritten too (a later restore or reopen reads them); the checkpoints whose replay
        memory held an original glitch no longer describe a state that existed, so they are
        dropped (those at or before the first repaired frame stay)."""
        held: dict[int, int] = {}
        for frame in sorted(glitches):
            seq = self.replay.first_seq_at_or_after(frame)
            if seq is not None and seq < self.replay.added and \
                    int(self.replay.export(seq, seq + 1)["frame"][0]) == frame:
                held[frame] = seq
        if not held:
            return RepairReport((), tuple(sorted(glitches)), ())
        for frame in held:
            t = self._held_transition(frame)
            assert t is not None
            names = ",".join(v.detector for v in glitches[frame])
            self._quarantine.append((frame, t.episode, f"{action} {names}",
                                     quarantine_blob(replace(t, violations=glitches[frame]))))
            self.record_violations(frame, t.episode, glitches[frame], action)
        # first the restore points whose replay memory held an original glitch (checkpoints
        # ascend in `added`; the creation's holds nothing): a crash before the repair's commit
        # leaves a newest checkpoint that reads no rewritten block
        first_seq = min(held.values())
        keep = max(f for f, c in self.storage.checkpoints.items() if c.added <= first_seq)
        stale = tuple(sorted(f for f in self.storage.checkpoints if f > keep))
        if stale:
            self.storage.commit(Commit(self.frame, self.pending_reseed, drop=Drop(
                checkpoints_after=keep, blocks_past_seq=self.replay.added,
                weights=frozenset(), history_from_frame=self.frame + 1)))
        self.state.repair_dead_ends(list(held.values()))
        b, replay = self.config.block_size, self.replay
        for j in sorted({seq // b + 1 for seq in held.values()}):
            lo, hi = (j - 1) * b, j * b
            if hi > replay.added:
                continue  # not a block yet: the checkpoint's tail holds it
            if replay.holds(lo, hi):
                arrays = replay.export(lo, hi)
            else:  # partly evicted: the stored block with its held rows rewritten
                arrays = {k: v.copy() for k, v in self.storage.read_block(j).items()}
                fresh = replay.export(replay.start, hi)
                for k in arrays:
                    arrays[k][replay.start - lo:] = fresh[k]
            self.storage.put_block(j, arrays)
        self._checkpoint("repair")
        return RepairReport(tuple(sorted(held)), tuple(sorted(set(glitches) - set(held))),
                            stale)

    def progress(self) -> Progress:
        r, c = self.replay, self.state.counters
        return Progress(self.frame, max(c.episode + 1, 0), self.learner.updates,
                        self.last_return, self.last_loss, self.learner.epsilon(c.epsilon_step),
                        r.frame_window(), r.size, r.capacity, self.episode_ended,
                        self.learner.update_impl())

    @property
    def episode_ended(self) -> bool:
        """The newest step ended its episode (or none has begun): the next step resets."""
        return self.state.needs_reset

    def violations(self) -> list[StoredViolation]:
        return self.storage.violations()

    def restores(self) -> list[RestoreReport]:
        return self.storage.restores()

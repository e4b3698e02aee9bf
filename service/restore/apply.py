"""Applying a restore plan: read everything the plan needs first (a corrupt file then stops the
restore before anything changed), then change the live state, then commit one transaction."""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from service import checkpoint
from service.records import Transition
from service.replay import Arrays
from service.restore.plan import RestorePlan
from service.storage import codec

if TYPE_CHECKING:
    from service.run import Run


@dataclass(frozen=True)
class RestoreReport:
    id: int
    mode: str
    reason: str
    violation_id: int | None
    target_frame: int
    checkpoint_frame: int | None  # exact mode
    case: int | None  # paper mode
    frame_before: int
    frame_after: int
    frames_discarded: int
    quarantined: int
    weights_source: str
    seconds: float  # until the commit began (the commit itself is one fsynced transaction)
    reseed: int


def quarantine_blob(t: Transition) -> bytes:
    one: Arrays = {
        "obs": t.obs[None], "action": t.action[None], "reward": np.array([t.reward], np.float32),
        "next_obs": t.next_obs[None], "terminated": np.array([t.terminated]),
        "truncated": np.array([t.truncated]), "frame": np.array([t.frame], np.int64),
        "episode": np.array([t.episode], np.int64), "flagged": np.array([t.flagged])}
    return codec.encode_block({k: np.ascontiguousarray(v) for k, v in one.items()})


def _rows_of(arrays: Arrays, reason: str) -> list[tuple[int, int, str, bytes]]:
    out = []
    for i in np.flatnonzero(arrays["flagged"]):
        one = {k: np.ascontiguousarray(v[i : i + 1]) for k, v in arrays.items()}
        out.append((int(one["frame"][0]), int(one["episode"][0]), reason,
                    codec.encode_block(one)))
    return out


def _reseed(run: Run, plan: RestorePlan) -> int:
    count = run.storage.conn.execute("SELECT COUNT(*) FROM restores WHERE run_id=?",
                                     (run.id,)).fetchone()[0]
    key = f"{run.config.seed}:{count}:{plan.frame_after}".encode()
    return int.from_bytes(hashlib.sha256(key).digest()[:8], "little") >> 1


def apply_plan(run: Run, plan: RestorePlan, reason: str, pending: tuple[Transition, ...],
               t0: float) -> RestoreReport:
    storage, replay, b = run.storage, run.replay, run.config.block_size
    # 1. read: blocks, checkpoint or weight snapshot (raises before any change)
    blocks = {j: storage.read_block(j) for j in plan.blocks}
    loaded_files = storage.read_checkpoint(plan.checkpoint_frame) \
        if plan.checkpoint_frame is not None else None
    weights = storage.read_weights(plan.weights_index) \
        if plan.weights_index is not None else None
    # transitions thrown away that a detector flagged are kept apart for inspection
    d_lo, d_hi = plan.discard
    held_lo = max(d_lo, replay.start)
    quarantine = _rows_of(replay.export(held_lo, d_hi), "discarded by restore") \
        if held_lo < d_hi and replay.any_flagged(held_lo, d_hi) else []
    evicted_hi = min(d_hi, replay.start)  # discarded transitions only Storage still holds
    for j in range(d_lo // b + 1, (evicted_hi - 1) // b + 2) if d_lo < evicted_hi else ():
        arr = blocks[j] if j in blocks else storage.read_block(j)
        lo = (j - 1) * b
        keep = slice(max(d_lo, lo) - lo, min(evicted_hi, lo + b) - lo)
        quarantine += _rows_of({k: v[keep] for k, v in arr.items()}, "discarded by restore")
    quarantine += [(t.frame, t.episode, ",".join(v.detector for v in t.violations),
                    quarantine_blob(t)) for t in pending]

    # 2. change the live state
    frame_before = run.frame
    buffers = run.take_buffers(plan.frame_after)
    for j, arr in blocks.items():
        lo = (j - 1) * b
        s_lo, s_hi = max(lo, plan.from_blocks[0]), min(lo + b, plan.from_blocks[1])
        if s_lo < s_hi:
            replay.write(s_lo, {k: v[s_lo - lo : s_hi - lo] for k, v in arr.items()})
    loaded = None
    if loaded_files is not None:
        loaded = checkpoint.load(*loaded_files, run.learner, run.gens)
        t_lo, t_hi = plan.from_tail
        if t_lo < t_hi:
            off = t_lo - loaded.tail_lo
            replay.write(t_lo, {k: v[off : off + t_hi - t_lo] for k, v in loaded.tail.items()})
        run.counters, run.episode = loaded.counters, loaded.episode
    if weights is not None:
        run.learner.load_policy(weights)
    replay.set_extent(plan.replay_lo, plan.replay_hi)
    run.counters.frame = plan.frame_after
    reseed = _reseed(run, plan)
    if loaded is not None and not run.config.restore_new_episode:
        run.continue_episode(loaded)
        run.pending_reseed = None
    else:
        run.episode = checkpoint.EpisodeState(needs_reset=True)
        run.pending_reseed = reseed
    if plan.mode == "paper":  # the restored state is new: make it durable as a checkpoint
        run.put_checkpoint("restore")

    # 3. one transaction: rows dropped, records added
    seconds = time.perf_counter() - t0
    record = {
        "reason": reason, "violation_id": None, "mode": plan.mode,
        "target_frame": plan.target_frame, "checkpoint_frame": plan.checkpoint_frame,
        "paper_case": plan.case, "frame_before": frame_before, "frame_after": plan.frame_after,
        "frames_discarded": plan.frames_discarded, "quarantined": len(quarantine),
        "weights_source": plan.weights_source, "seconds": seconds, "reseed": reseed}
    buffers.frame, buffers.pending_reseed = run.frame, run.pending_reseed
    buffers.quarantine = [*buffers.quarantine, *quarantine]
    buffers.restore, buffers.drop = record, plan.drop
    if pending and pending[0].violations:  # the violation that caused this rollback
        buffers.restore_violation = len(buffers.violations) - len(pending[0].violations)
    storage.commit(buffers)
    return RestoreReport(
        id=buffers.ids["restore"], mode=plan.mode, reason=reason,
        violation_id=buffers.ids.get("restore_violation"), target_frame=plan.target_frame,
        checkpoint_frame=plan.checkpoint_frame, case=plan.case, frame_before=frame_before,
        frame_after=plan.frame_after, frames_discarded=plan.frames_discarded,
        quarantined=len(quarantine), weights_source=plan.weights_source, seconds=seconds,
        reseed=reseed)

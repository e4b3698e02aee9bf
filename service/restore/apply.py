"""Applying a restore plan, in three steps that the run orchestrates (service/run.py):

1. read (service/restore/inputs.py: every file the plan needs, so that a corrupt one stops
   the restore before anything changed) and collect what the restore throws away
   (`discarded`: the flagged transitions among them, kept apart for inspection);
2. change the learning state (LearningState.apply_restore);
3. one transaction: rows dropped, records added (`commit_restore`).

Nothing here knows the run: it reads the storage and the replay memory it is given.
"""

from __future__ import annotations

import hashlib
import time

import numpy as np

from service.records import Transition
from service.replay import Arrays, ReplayMemory
from service.restore.inputs import RestoreInputs
from service.restore.plan import RestorePlan
from service.restore.report import RestoreReport
from service.storage import Commit, Storage, codec

QuarantineRow = tuple[int, int, str, bytes]


def restore_record(*, reason: str, mode: str, target_frame: int | None,
                   checkpoint_frame: int | None, paper_case: int | None, frame_before: int,
                   frame_after: int, frames_discarded: int, quarantined: int,
                   weights_source: str, seconds: float, reseed: int) -> dict[str, object]:
    """The restores row: one shape for every restore (a rollback, a person's, a reopen at an
    earlier frame)."""
    return {"reason": reason, "violation_id": None, "mode": mode, "target_frame": target_frame,
            "checkpoint_frame": checkpoint_frame, "paper_case": paper_case,
            "frame_before": frame_before, "frame_after": frame_after,
            "frames_discarded": frames_discarded, "quarantined": quarantined,
            "weights_source": weights_source, "seconds": seconds, "reseed": reseed}


def restore_seed(run_seed: int, restores_before: int, frame_after: int) -> int:
    """The exploration seed after a restore: new per restore, reproducible from the run."""
    key = f"{run_seed}:{restores_before}:{frame_after}".encode()
    return int.from_bytes(hashlib.sha256(key).digest()[:8], "little") >> 1


def quarantine_blob(t: Transition) -> bytes:
    one: Arrays = {
        "obs": t.obs[None], "action": t.action[None], "reward": np.array([t.reward], np.float32),
        "next_obs": t.next_obs[None], "terminated": np.array([t.terminated]),
        "truncated": np.array([t.truncated]), "frame": np.array([t.frame], np.int64),
        "episode": np.array([t.episode], np.int64), "flagged": np.array([t.flagged])}
    return codec.encode_block({k: np.ascontiguousarray(v) for k, v in one.items()})


def _rows_of(arrays: Arrays, reason: str) -> list[QuarantineRow]:
    out = []
    for i in np.flatnonzero(arrays["flagged"]):
        one = {k: np.ascontiguousarray(v[i : i + 1]) for k, v in arrays.items()}
        out.append((int(one["frame"][0]), int(one["episode"][0]), reason,
                    codec.encode_block(one)))
    return out


def discarded(replay: ReplayMemory, storage: Storage, plan: RestorePlan,
              inputs: RestoreInputs, pending: tuple[Transition, ...]) -> list[QuarantineRow]:
    """Quarantine rows for what the plan throws away that a detector flagged: in the replay
    memory, in evicted blocks, and the pending transitions that caused the restore."""
    b = replay.block_size
    d_lo, d_hi = plan.discard
    held_lo = max(d_lo, replay.start)
    rows = _rows_of(replay.export(held_lo, d_hi), "discarded by restore") \
        if held_lo < d_hi and replay.any_flagged(held_lo, d_hi) else []
    evicted_hi = min(d_hi, replay.start)  # discarded transitions only Storage still holds
    for j in range(d_lo // b + 1, (evicted_hi - 1) // b + 2) if d_lo < evicted_hi else ():
        arr = inputs.blocks[j] if j in inputs.blocks else storage.read_block(j)
        lo = (j - 1) * b
        keep = slice(max(d_lo, lo) - lo, min(evicted_hi, lo + b) - lo)
        rows += _rows_of({k: v[keep] for k, v in arr.items()}, "discarded by restore")
    rows += [(t.frame, t.episode, ",".join(v.detector for v in t.violations),
              quarantine_blob(t)) for t in pending]
    return rows


def commit_restore(storage: Storage, plan: RestorePlan, buffers: Commit,
                   quarantine: list[QuarantineRow], reason: str,
                   pending: tuple[Transition, ...], frame_before: int, frame_now: int,
                   pending_reseed: int | None, reseed: int, t0: float) -> RestoreReport:
    """Step 3: the buffered records, the quarantine, the restore row and the plan's drops in
    one transaction, at `frame_now` (where the restore left the run)."""
    seconds = time.perf_counter() - t0
    record = restore_record(
        reason=reason, mode=plan.mode, target_frame=plan.target_frame,
        checkpoint_frame=plan.checkpoint_frame, paper_case=plan.case,
        frame_before=frame_before, frame_after=plan.frame_after,
        frames_discarded=plan.frames_discarded, quarantined=len(quarantine),
        weights_source=plan.weights_source, seconds=seconds, reseed=reseed)
    buffers.frame, buffers.pending_reseed = frame_now, pending_reseed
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

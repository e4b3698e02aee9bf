"""Reopening a run: its learning state comes back from the newest durable checkpoint."""

from __future__ import annotations

import time

import torch

from service.errors import CorruptFile, InvalidValue, NotFound
from service.learning_state import LearningState
from service.restore.apply import restore_record
from service.storage import Commit, Drop, Storage


def resume(state: LearningState, storage: Storage, at_frame: int | None,
           pending: int | None) -> dict[str, torch.Tensor]:
    """Load the newest durable checkpoint at or before `at_frame` (any when None) into a
    freshly built learning state, verify its digest, and drop the checkpoints after it
    (reopening earlier is a restore: it leaves the same record as one). Returns the
    checkpoint's tensors (the run reads what else it stored there)."""
    t0 = time.perf_counter()
    if not storage.checkpoints:
        raise NotFound(f"run {storage.run_id} has no durable checkpoint (its creation was "
                       f"interrupted)")
    frames = sorted(f for f in storage.checkpoints if at_frame is None or f <= at_frame)
    if not frames:
        raise InvalidValue("at_frame", at_frame, "no checkpoint at or before it")
    row = storage.checkpoints[frames[-1]]
    tensors, meta = storage.read_checkpoint(row.frame)
    needed = state.blocks_to_reopen(meta, row.start)
    missing = [j for j in needed if j not in storage.blocks]
    if missing:
        raise CorruptFile(storage.name_of("blocks"), f"block B_{missing[0]} is missing")
    blocks = {j: storage.read_block(j) for j in needed}
    state.reopen(tensors, meta, row.start, row.added, blocks, pending)
    if state.digest() != row.digest:
        raise CorruptFile(storage.name_of(row.file),
                          "the restored learning state does not match its digest")
    newest = max(storage.checkpoints)
    if row.frame == newest:
        return tensors
    b = state.replay.block_size
    record = restore_record(
        reason=f"reopened at_frame={at_frame}", mode="exact", target_frame=at_frame,
        checkpoint_frame=row.frame, paper_case=None, frame_before=newest,
        frame_after=row.frame, frames_discarded=newest - row.frame, quarantined=0,
        weights_source=f"checkpoint@{row.frame}", seconds=time.perf_counter() - t0,
        reseed=pending or 0)
    storage.commit(Commit(row.frame, pending, restore=record, drop=Drop(
        checkpoints_after=row.frame, blocks_past_seq=row.added,
        weights=frozenset(j for j in storage.weights if j >= 1 and (j - 1) * b >= row.start),
        history_from_frame=row.frame)))
    return tensors

"""Reopening a run: its learning state comes back from the newest durable checkpoint."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from service import checkpoint
from service.errors import CorruptFile, InvalidValue, NotFound
from service.state import digest
from service.storage import Commit, Drop

if TYPE_CHECKING:
    from service.run import Run


def resume(run: Run, at_frame: int | None, pending: int | None) -> None:
    """Load the newest durable checkpoint at or before `at_frame` (any when None) into a
    freshly built run, verify its digest, and drop the checkpoints after it."""
    t0 = time.perf_counter()
    if not run.storage.checkpoints:
        raise NotFound(f"run {run.id} has no durable checkpoint (its creation was "
                       f"interrupted)")
    frames = sorted(f for f in run.storage.checkpoints if at_frame is None or f <= at_frame)
    if not frames:
        raise InvalidValue("at_frame", at_frame, "no checkpoint at or before it")
    row = run.storage.checkpoints[frames[-1]]
    tensors, meta = run.storage.read_checkpoint(row.frame)
    loaded = checkpoint.load(tensors, meta, run.learner, run.gens)
    b = run.config.block_size
    for j in range(row.start // b + 1, loaded.tail_lo // b + 1):
        if j not in run.storage.blocks:
            raise CorruptFile(run.storage.root / "blocks", f"block B_{j} is missing")
        arrays = run.storage.read_block(j)
        lo = max(row.start, (j - 1) * b)
        run.replay.write(lo, {k: v[lo - (j - 1) * b:] for k, v in arrays.items()})
    run.replay.write(loaded.tail_lo, loaded.tail)
    run.replay.set_extent(row.start, row.added)
    run.counters, run.episode = loaded.counters, loaded.episode
    run.episode.needs_reset = True  # the env process is new: begin a fresh episode
    run.pending_reseed = pending
    if digest(run.learner, run.counters, run.gens, run.replay) != row.digest:
        raise CorruptFile(run.storage.path_of(row.file),
                          "the restored learning state does not match its digest")
    newest = max(run.storage.checkpoints)
    if row.frame != newest:  # reopening earlier is a restore: it leaves the same record
        record = {
            "reason": f"reopened at_frame={at_frame}", "violation_id": None, "mode": "exact",
            "target_frame": at_frame, "checkpoint_frame": row.frame, "paper_case": None,
            "frame_before": newest, "frame_after": row.frame,
            "frames_discarded": newest - row.frame, "quarantined": 0,
            "weights_source": f"checkpoint@{row.frame}", "seconds": time.perf_counter() - t0,
            "reseed": pending or 0}
        run.storage.commit(Commit(row.frame, pending, restore=record, drop=Drop(
            checkpoints_after=row.frame, blocks_past_seq=row.added,
            weights=frozenset(j for j in run.storage.weights
                              if j >= 1 and (j - 1) * b >= row.start),
            history_from_frame=row.frame)))


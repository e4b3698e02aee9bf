"""The restore plan's input, read from a live run: its extent, checkpoints, blocks and weight
snapshots, and the seq at which the target frame begins."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from service.restore.plan import CheckpointInfo, StoredState

if TYPE_CHECKING:
    from service.run import Run


def stored_state(run: Run, frame: int) -> StoredState:
    target_seq = run.replay.first_seq_at_or_after(frame)
    if target_seq is None:
        target_seq = _seq_from_blocks(run, frame)
    return StoredState(
        now=run.frame, start=run.replay.start, added=run.replay.added,
        capacity=run.replay.capacity, block_size=run.config.block_size,
        checkpoints=tuple(CheckpointInfo(c.frame, c.added, c.size) for c in run.checkpoints()),
        blocks=frozenset(run.storage.blocks), weights=frozenset(run.storage.weights),
        target_seq=target_seq)


def _seq_from_blocks(run: Run, frame: int) -> int:
    """The first seq with frame >= `frame` among evicted transitions (frames grow with seq)."""
    for j in sorted(run.storage.blocks):
        row = run.storage.blocks[j]
        if frame < row.frame_hi:
            frames = run.storage.read_block(j)["frame"]
            return row.seq_lo + int(np.searchsorted(frames, frame))
    return run.replay.start

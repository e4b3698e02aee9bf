"""What a restore reads before it changes anything: the plan's input (the stored state's
extent, checkpoints, blocks and weight snapshots, and the seq at which the target frame
begins), then the files the plan needs. A corrupt file stops the restore here."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from service.replay import Arrays, ReplayMemory
from service.restore.plan import CheckpointInfo, RestorePlan, StoredState
from service.storage import Storage


def stored_state(storage: Storage, replay: ReplayMemory, now: int, block_size: int,
                 frame: int) -> StoredState:
    target_seq = replay.first_seq_at_or_after(frame)
    if target_seq is None:
        target_seq = _seq_from_blocks(storage, replay, frame)
    return StoredState(
        now=now, start=replay.start, added=replay.added, capacity=replay.capacity,
        block_size=block_size,
        checkpoints=tuple(CheckpointInfo(c.frame, c.added, c.size)
                          for c in (storage.checkpoints[f] for f in sorted(storage.checkpoints))),
        blocks=frozenset(storage.blocks), weights=frozenset(storage.weights),
        target_seq=target_seq)


def _seq_from_blocks(storage: Storage, replay: ReplayMemory, frame: int) -> int:
    """The first seq with frame >= `frame` among evicted transitions (frames grow with seq)."""
    for j in sorted(storage.blocks):
        row = storage.blocks[j]
        if frame < row.frame_hi:
            frames = storage.read_block(j)["frame"]
            return row.seq_lo + int(np.searchsorted(frames, frame))
    return replay.start


@dataclass(frozen=True)
class RestoreInputs:
    blocks: dict[int, Arrays]
    checkpoint: tuple[dict[str, torch.Tensor], dict[str, object]] | None  # exact mode
    weights: dict[str, torch.Tensor] | None  # paper mode: W_j


def read_inputs(storage: Storage, plan: RestorePlan) -> RestoreInputs:
    return RestoreInputs(
        blocks={j: storage.read_block(j) for j in plan.blocks},
        checkpoint=(storage.read_checkpoint(plan.checkpoint_frame)
                    if plan.checkpoint_frame is not None else None),
        weights=(storage.read_weights(plan.weights_index)
                 if plan.weights_index is not None else None))

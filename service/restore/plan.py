"""The restore plan: a pure function of what is stored and the target frame.

Seq numbers: the replay memory holds seq [start, added); block B_j holds seq
[(j-1)*b, j*b) (b = block_size); W_j are the policy weights taken when B_j began to be evicted,
W_0 the initial weights. Without quarantined transitions seq == frame.
"""

from __future__ import annotations

from dataclasses import dataclass

from service.errors import InvalidFrame, InvalidValue
from service.storage import Drop


@dataclass(frozen=True)
class CheckpointInfo:
    frame: int
    added: int
    size: int

    @property
    def start(self) -> int:
        return self.added - self.size


@dataclass(frozen=True)
class StoredState:
    now: int  # the next frame to collect
    start: int  # replay memory: seq [start, added)
    added: int
    capacity: int
    block_size: int
    checkpoints: tuple[CheckpointInfo, ...]  # ascending by frame
    blocks: frozenset[int]
    weights: frozenset[int]
    target_seq: int  # seq of the first transition with frame >= target (added if none)


@dataclass(frozen=True)
class RestorePlan:
    mode: str
    target_frame: int
    frame_after: int
    replay_lo: int  # the replay memory afterwards holds seq [replay_lo, replay_hi)
    replay_hi: int
    from_blocks: tuple[int, int]  # seq range reloaded from blocks (empty: lo == hi)
    from_tail: tuple[int, int]  # seq range reloaded from the checkpoint's tail
    blocks: tuple[int, ...]  # blocks to read
    checkpoint_frame: int | None  # exact mode
    case: int | None  # paper mode: 1, 2 or 3
    weights_source: str  # "checkpoint@c", "W_j", "unchanged"
    weights_index: int | None
    discard: tuple[int, int]  # seq range dropped from the learning state
    drop: Drop
    frames_discarded: int  # frames of history thrown away: now - frame_after


def _check_target(s: StoredState, frame: int) -> None:
    if frame > s.now:
        raise InvalidFrame(frame, f"is in the future: the run's next frame is {s.now}",
                           newest=s.now)
    oldest = s.checkpoints[0].frame if s.checkpoints else s.now
    if frame < oldest:
        raise InvalidFrame(frame, f"is older than Storage retains; the oldest restorable frame "
                                  f"is {oldest}", oldest=oldest, newest=s.now)


def _needed_blocks(s: StoredState, lo: int, hi: int, frame: int) -> tuple[int, ...]:
    if lo >= hi:
        return ()
    b = s.block_size
    needed = tuple(range(lo // b + 1, (hi - 1) // b + 2))
    missing = [j for j in needed if j not in s.blocks]
    if missing:
        oldest = s.checkpoints[0].frame if s.checkpoints else s.now
        raise InvalidFrame(frame, f"needs blocks {missing} that Storage no longer holds; the "
                                  f"oldest restorable frame is {oldest}", oldest=oldest)
    return needed


def _missing(s: StoredState, lo: int, hi: int) -> tuple[int, int]:
    """The part of [lo, hi) the replay memory does not hold now (it holds [start, added))."""
    return (lo, max(lo, min(hi, s.start)))


def _weights_after(s: StoredState, lo: int) -> frozenset[int]:
    """W_j stays only while B_j is (partly) evicted, i.e. begins before the new oldest seq."""
    b = s.block_size
    return frozenset(j for j in s.weights if j >= 1 and (j - 1) * b >= lo)


def plan_restore(s: StoredState, frame: int, mode: str) -> RestorePlan:
    _check_target(s, frame)
    if mode == "exact":
        return _plan_exact(s, frame)
    if mode == "paper":
        return _plan_paper(s, frame)
    raise InvalidValue("mode", mode, "must be 'exact' or 'paper'")


def _plan_exact(s: StoredState, frame: int) -> RestorePlan:
    if frame == s.now:
        return _plan_live(s, frame)
    c = [cp for cp in s.checkpoints if cp.frame <= frame][-1]
    lo, hi = c.start, c.added
    miss_lo, miss_hi = _missing(s, lo, hi)
    tail_lo = (hi // s.block_size) * s.block_size
    from_blocks = (miss_lo, max(miss_lo, min(miss_hi, tail_lo)))
    from_tail = (max(miss_lo, tail_lo), max(miss_hi, tail_lo)) if miss_hi > tail_lo \
        else (tail_lo, tail_lo)
    return RestorePlan(
        mode="exact", target_frame=frame, frame_after=c.frame, replay_lo=lo, replay_hi=hi,
        from_blocks=from_blocks, from_tail=from_tail,
        blocks=_needed_blocks(s, *from_blocks, frame), checkpoint_frame=c.frame, case=None,
        weights_source=f"checkpoint@{c.frame}", weights_index=None,
        discard=(hi, s.added),
        drop=Drop(checkpoints_after=c.frame, blocks_past_seq=hi,
                  weights=_weights_after(s, lo), history_from_frame=c.frame),
        frames_discarded=s.now - c.frame)


def _plan_live(s: StoredState, frame: int) -> RestorePlan:
    """Restore to F = now: nothing at or after F entered the learning state, so the live state
    is the newest restore point at or before F, and nothing is discarded. An inline detector's
    rollback is this case: the violating transition was never stored or trained on; rewinding
    to the block checkpoint would only throw good frames away."""
    return RestorePlan(
        mode="exact", target_frame=frame, frame_after=frame, replay_lo=s.start,
        replay_hi=s.added, from_blocks=(s.start, s.start), from_tail=(s.added, s.added),
        blocks=(), checkpoint_frame=None, case=None, weights_source="live",
        weights_index=None, discard=(s.added, s.added),
        drop=Drop(checkpoints_after=frame, blocks_past_seq=s.added, weights=frozenset(),
                  history_from_frame=frame),
        frames_discarded=0)


def _plan_paper(s: StoredState, frame: int) -> RestorePlan:
    b = s.block_size
    size = s.added - s.start
    n = s.added - s.target_seq  # N: transitions collected from the target frame on
    r = size - n  # R: good transitions left in the replay memory
    t = (s.start - 1) // b + 1 if s.start > 0 else 0  # B_t: newest (partly) evicted block
    hi = s.target_seq
    if r >= b:
        case, lo, w = 1, s.start, None
    elif r > 0:
        case, w = 2, t
        lo = (t - 1) * b if t >= 1 else s.start
    else:
        case = 3
        q = -r // b
        first = max(t - q - 1, 1)  # B_{t-q-1}; B_0 does not exist
        lo = min((first - 1) * b, hi) if t - q >= 1 else hi
        w = max(t - q - 1, 0)
    from_blocks = _missing(s, lo, hi)
    weights_source = "unchanged" if w is None else f"W_{w}"
    if w is not None and w not in s.weights:
        raise InvalidFrame(frame, f"needs weight snapshot W_{w}, which Storage no longer holds",
                           oldest=s.checkpoints[0].frame if s.checkpoints else None)
    return RestorePlan(
        mode="paper", target_frame=frame, frame_after=frame, replay_lo=lo, replay_hi=hi,
        from_blocks=from_blocks, from_tail=(hi, hi),
        blocks=_needed_blocks(s, *from_blocks, frame), checkpoint_frame=None, case=case,
        weights_source=weights_source, weights_index=w, discard=(hi, s.added),
        drop=Drop(checkpoints_after=frame, blocks_past_seq=hi,
                  weights=_weights_after(s, lo), history_from_frame=frame),
        frames_discarded=s.now - frame)

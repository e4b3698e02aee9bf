"""The restore plan is a pure function of stored state: checked here without any I/O."""

from __future__ import annotations

import pytest

from service.errors import InvalidFrame
from service.restore.plan import CheckpointInfo, StoredState, plan_restore


def state(target: int, **kw: object) -> StoredState:
    base: dict[str, object] = dict(
        now=650, start=250, added=650, capacity=400, block_size=100,
        checkpoints=tuple(CheckpointInfo(f, f, min(f, 400)) for f in range(0, 700, 100)),
        blocks=frozenset(range(1, 7)), weights=frozenset({0, 1, 2, 3}), target_seq=target)
    base.update(kw)
    return StoredState(**base)  # type: ignore[arg-type]


def test_exact_plan_reloads_only_what_the_ring_lost() -> None:
    p = plan_restore(state(300), 300, "exact")
    assert (p.checkpoint_frame, p.replay_lo, p.replay_hi) == (300, 0, 300)
    assert p.from_blocks == (0, 250) and p.blocks == (1, 2, 3)
    assert p.drop.checkpoints_after == 300 and p.drop.blocks_past_seq == 300
    assert p.drop.weights == frozenset({1, 2, 3})  # B_1..B_3 are live again at frame 300
    assert p.frames_discarded == 350
    near = plan_restore(state(620), 620, "exact")  # checkpoint 600 held [200, 600)
    assert near.from_blocks == (200, 250) and near.blocks == (3,)  # the ring lost 200..249


@pytest.mark.parametrize(("target", "case", "lo", "weights"), [
    (500, 1, 250, None), (300, 2, 200, 3), (120, 3, 0, 1), (40, 3, 0, 0)])
def test_paper_cases(target: int, case: int, lo: int, weights: int | None) -> None:
    p = plan_restore(state(target), target, "paper")
    assert (p.case, p.replay_lo, p.replay_hi, p.weights_index) == (case, lo, target, weights)
    assert p.frame_after == target and p.checkpoint_frame is None


def test_plan_refuses_future_old_and_missing() -> None:
    with pytest.raises(InvalidFrame, match="future"):
        plan_restore(state(650), 651, "exact")
    old = state(0, checkpoints=(CheckpointInfo(300, 300, 300),))
    with pytest.raises(InvalidFrame, match="oldest restorable frame is 300"):
        plan_restore(old, 200, "exact")
    gone = state(120, blocks=frozenset({2, 3, 4, 5, 6}))
    with pytest.raises(InvalidFrame, match=r"needs blocks \[1\]"):
        plan_restore(gone, 120, "paper")

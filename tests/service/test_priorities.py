"""Prioritized replay's sum tree: sampling in proportion to p ** alpha, importance weights,
the tree rebuilt bit for bit from its leaves, and the digest covering every priority."""

from __future__ import annotations

import numpy as np
import pytest
from service_support import small_config

from service import Run
from service.errors import InvalidValue
from service.priorities import SumTree
from service.records import Transition
from service.replay import ReplayMemory


def tree_with(priorities: list[float], alpha: float = 1.0) -> SumTree:
    t = SumTree(len(priorities), alpha, 0.4, 100, 1e-9)
    t.update(np.arange(len(priorities), dtype=np.int64), np.array(priorities) - 1e-9)
    return t


def test_sampling_follows_the_priorities() -> None:
    t = tree_with([1.0, 3.0, 0.0, 6.0, 0.0])  # capacity 5: leaves padded to 8
    slots, _ = t.sample(20_000, 5, np.random.default_rng(0), 0)
    freq = np.bincount(slots, minlength=5) / slots.size
    assert freq[2] == freq[4] == 0.0
    np.testing.assert_allclose(freq[[0, 1, 3]], [0.1, 0.3, 0.6], atol=0.01)


def test_alpha_flattens_and_weights_undo_the_bias() -> None:
    t = tree_with([1.0, 4.0], alpha=0.5)  # p ** 0.5: 1 and 2, P = 1/3 and 2/3
    slots, w = t.sample(64, 2, np.random.default_rng(1), frame=100)  # beta annealed to 1
    assert set(slots.tolist()) == {0, 1}
    # w_i = (N P_i) ** -1 / max: 1 for slot 0 (P=1/3), 0.5 for slot 1
    np.testing.assert_allclose(w[slots == 0], 1.0)
    np.testing.assert_allclose(w[slots == 1], 0.5)
    assert t.beta(0) == 0.4 and t.beta(50) == pytest.approx(0.7)


def test_a_new_transition_gets_the_largest_priority_and_reload_is_bit_exact() -> None:
    rng = np.random.default_rng(2)
    t = SumTree(37, 0.6, 0.4, 100, 1e-6)
    t.set_new(0, 37)
    for _ in range(50):  # many partial updates, duplicates within a batch included
        slots = rng.integers(0, 37, 16)
        t.update(slots, rng.exponential(size=16))
    assert t.max_priority > 1.0
    t.set_new(5, 6)
    assert t.leaves()[5] == t.max_priority ** 0.6
    copy = SumTree(37, 0.6, 0.4, 100, 1e-6)
    copy.load(t.leaves(), t.max_priority)
    assert np.array_equal(copy._tree, t._tree)  # internal sums too, bit for bit
    with pytest.raises(InvalidValue, match="td_abs"):
        t.update(np.array([1]), np.array([np.nan]))


def test_replay_clears_priorities_outside_its_extent() -> None:
    m = ReplayMemory(20, (1,), 1, 10, priorities=SumTree(20, 0.6, 0.4, 10, 1e-6))
    for f in range(15):
        m.add(Transition(np.zeros(1, np.float32), np.zeros(1, np.int64), 0.0,
                         np.zeros(1, np.float32), False, False, f, 0))
    assert (m.priorities.leaves()[:15] > 0).all() and not m.priorities.leaves()[15:].any()
    m.set_extent(3, 12)
    leaves = m.priorities.leaves()
    assert (leaves[3:12] > 0).all() and not leaves[:3].any() and not leaves[12:].any()
    batch = m.sample(32, np.random.default_rng(0))
    assert batch.slots is not None and set(batch.slots.tolist()) <= set(range(3, 12))


def test_digest_covers_the_priorities(make_run) -> None:  # type: ignore[no-untyped-def]
    run = make_run(algo="double_dqn", prioritized=True)
    run.step(180)
    before = run.digest()
    tree = run.replay.priorities
    leaves = tree.leaves()
    leaves[7] = np.nextafter(leaves[7], np.inf)  # one priority, one ulp
    tree.load(leaves, tree.max_priority)
    assert run.digest() != before
    # a run without priorities digests differently from one with them (the layout is covered)
    plain = Run.create(small_config(algo="double_dqn"), run.storage.data_dir)
    try:
        assert plain.replay.layout()["prioritized"] is False
    finally:
        plain.close()

from __future__ import annotations

import hashlib
from collections import deque

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from service.errors import InvalidValue
from service.records import Transition
from service.replay import ReplayMemory


def transition(frame: int, obs_dim: int = 3, reward: float = 1.0) -> Transition:
    obs = np.full(obs_dim, frame, np.float32)
    return Transition(obs, np.array([frame % 2], np.int64), reward, obs + 1, False, False,
                      frame, frame // 10)


def test_ring_keeps_newest_capacity_frames_oldest_first() -> None:
    m = ReplayMemory(capacity=20, obs_shape=(3,), action_dims=1, block_size=10)
    for f in range(57):
        m.add(transition(f))
    assert m.size == 20 and m.added == 57 and m.start == 37
    assert m.frames().tolist() == list(range(37, 57))
    assert m.export(40, 42)["obs"][:, 0].tolist() == [40.0, 41.0]


@settings(max_examples=40, deadline=None)
@given(capacity_blocks=st.integers(2, 5), n=st.integers(0, 120))
def test_ring_matches_a_fifo_queue(capacity_blocks: int, n: int) -> None:
    m = ReplayMemory(capacity=capacity_blocks * 7, obs_shape=(2,), action_dims=1, block_size=7)
    q: deque[int] = deque(maxlen=capacity_blocks * 7)
    for f in range(n):
        m.add(transition(f, obs_dim=2))
        q.append(f)
    assert m.frames().tolist() == list(q)


def test_sample_draws_only_held_transitions_reproducibly() -> None:
    m = ReplayMemory(capacity=20, obs_shape=(3,), action_dims=1, block_size=10)
    for f in range(35):
        m.add(transition(f))
    a = m.sample(64, np.random.default_rng(1))
    b = m.sample(64, np.random.default_rng(1))
    assert np.array_equal(a.obs, b.obs)
    assert set(a.obs[:, 0].astype(int)) <= set(range(15, 35))
    assert np.array_equal(a.next_obs, a.obs + 1)


def test_nan_transition_rejected_naming_it_and_nothing_changes() -> None:
    m = ReplayMemory(capacity=20, obs_shape=(3,), action_dims=1, block_size=10)
    m.add(transition(0))
    with pytest.raises(InvalidValue, match="frame 1"):
        m.add(transition(1, reward=float("nan")))
    assert m.frames().tolist() == [0]


def test_rewind_and_reload_restores_contents_and_hash() -> None:
    m = ReplayMemory(capacity=20, obs_shape=(3,), action_dims=1, block_size=10)
    for f in range(30):
        m.add(transition(f))
    saved = m.export(m.start, m.added)
    h0 = hashlib.sha256()
    m.hash_into(h0)
    start, added = m.start, m.added
    for f in range(30, 45):
        m.add(transition(f))
    m.write(start, {k: v[: 15] for k, v in saved.items()})  # the overwritten part
    m.set_extent(start, added)
    h1 = hashlib.sha256()
    m.hash_into(h1)
    assert m.frames().tolist() == list(range(10, 30))
    assert h0.hexdigest() == h1.hexdigest()


def test_eviction_block_and_seq_lookup() -> None:
    m = ReplayMemory(capacity=20, obs_shape=(3,), action_dims=1, block_size=10)
    for f in range(20):
        assert m.next_eviction_block() is None
        m.add(transition(f))
    assert m.next_eviction_block() == 1  # B_1 = seq [0, 10) is next to go
    m.add(transition(20))
    assert m.next_eviction_block() is None
    assert m.first_seq_at_or_after(5) == 5
    assert m.first_seq_at_or_after(0) is None  # frame 0 was evicted
    assert m.first_seq_at_or_after(100) == m.added


@settings(max_examples=60, deadline=None)
@given(ops=st.lists(st.tuples(st.sampled_from(["add", "rewind", "digest"]),
                              st.integers(1, 45)), max_size=25))
def test_cached_block_hashes_agree_with_a_full_recompute(ops: list[tuple[str, int]]) -> None:
    m = ReplayMemory(capacity=30, obs_shape=(2,), action_dims=1, block_size=10)
    frame = 0
    history: dict[int, Transition] = {}
    for op, n in ops:
        if op == "add":
            for _ in range(n):
                t = transition(frame, obs_dim=2, reward=float(frame))
                history[m.added] = t
                m.add(t)
                frame += 1
        elif op == "rewind":  # move back n, reload what the ring lost from `history`
            added = max(0, m.added - n)
            start = max(0, added - m.capacity)
            lost = [history[s] for s in range(start, min(added, m.start))]
            if lost:
                arr = m.empty_arrays(len(lost))
                for i, t in enumerate(lost):
                    for k in arr:
                        arr[k][i] = getattr(t, k, t.flagged) if k != "flagged" else t.flagged
                m.write(start, arr)
            m.set_extent(start, added)
        cached, full = hashlib.sha256(), hashlib.sha256()
        m.hash_into(cached, cached=True)
        m.hash_into(full, cached=False)
        assert cached.digest() == full.digest()

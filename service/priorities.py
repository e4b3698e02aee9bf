"""Prioritized experience replay's priorities (Schaul et al. 2016): a sum tree over the replay
memory's slots.

Slot i is sampled with probability p_i / sum(p), where p_i = (|td_i| + eps) ** alpha; a new
transition gets the largest priority seen so far, so it is replayed at least once soon. The
importance weight of a sample is (N * P(i)) ** -beta normalised by the batch's largest, with
beta annealed from `per_beta` to 1 over `per_beta_frames` frames.

Every internal node is recomputed as left + right from its children (never by adding a
delta), so the tree is a pure function of its leaves: loading the leaves back (an exact
restore, a reopen) rebuilds it bit for bit, and the digest only needs the leaves and the
running maximum.
"""

from __future__ import annotations

import hashlib

import numpy as np
from numpy.typing import NDArray

from service.errors import InvalidValue


class SumTree:
    def __init__(self, capacity: int, alpha: float, beta: float, beta_frames: int,
                 eps: float) -> None:
        self.capacity = capacity
        self.alpha, self.beta0, self.beta_frames, self.eps = alpha, beta, beta_frames, eps
        self._leaves = 1 << max(0, (capacity - 1).bit_length())
        self._tree = np.zeros(2 * self._leaves, np.float64)  # node k: children 2k, 2k+1
        self.max_priority = 1.0  # of |td| + eps, before the exponent

    @property
    def total(self) -> float:
        return float(self._tree[1])

    def leaves(self) -> NDArray[np.float64]:
        """p_i ** alpha of every slot (0: not held); a copy."""
        return self._tree[self._leaves : self._leaves + self.capacity].copy()

    def _set(self, slots: NDArray[np.int64], values: NDArray[np.float64]) -> None:
        nodes = slots + self._leaves
        self._tree[nodes] = values
        nodes = np.unique(nodes >> 1)
        while nodes.size and nodes[0] >= 1:
            self._tree[nodes] = self._tree[2 * nodes] + self._tree[2 * nodes + 1]
            if nodes[0] == 1:
                break
            nodes = np.unique(nodes >> 1)

    def set_new(self, lo_slot: int, hi_slot: int) -> None:
        """Slots [lo_slot, hi_slot) were just written: the largest priority so far."""
        slots = np.arange(lo_slot, hi_slot, dtype=np.int64)
        self._set(slots, np.full(slots.size, self.max_priority ** self.alpha))

    def clear(self, keep: NDArray[np.bool_]) -> None:
        """Slots outside `keep` (a mask over slots) hold nothing: priority 0."""
        gone = np.flatnonzero(~keep)
        if gone.size:
            self._set(gone.astype(np.int64), np.zeros(gone.size))

    def update(self, slots: NDArray[np.int64], td_abs: NDArray[np.floating]) -> None:
        if td_abs.shape != slots.shape or not np.isfinite(td_abs).all():
            raise InvalidValue("td_abs", td_abs.shape, f"need {slots.shape} finite values")
        p = np.abs(td_abs.astype(np.float64)) + self.eps
        self.max_priority = max(self.max_priority, float(p.max()))
        # a slot drawn twice in a batch keeps its last value, like a loop over the batch would
        last = len(slots) - 1 - np.unique(slots[::-1], return_index=True)[1]
        self._set(slots[last], p[last] ** self.alpha)

    def beta(self, frame: int) -> float:
        return self.beta0 + (1.0 - self.beta0) * min(1.0, frame / self.beta_frames)

    def sample(self, batch_size: int, size: int, rng: np.random.Generator, frame: int
               ) -> tuple[NDArray[np.int64], NDArray[np.float32]]:
        """(slots, importance weights): one draw per equal share of the total (stratified)."""
        total = self.total
        if total <= 0.0:
            raise InvalidValue("priorities", total, "no slot has a positive priority")
        u = (np.arange(batch_size) + rng.random(batch_size)) * (total / batch_size)
        node = np.ones(batch_size, np.int64)
        tree = self._tree
        while node[0] < self._leaves:
            left = 2 * node
            go_right = u >= tree[left]
            u = np.where(go_right, u - tree[left], u)
            node = np.where(go_right, left + 1, left)
        slots = np.minimum(node - self._leaves, self.capacity - 1)
        # float rounding can land on an empty leaf at the right edge: take its nearest held one
        empty = tree[slots + self._leaves] <= 0.0
        if empty.any():
            held = np.flatnonzero(tree[self._leaves : self._leaves + self.capacity] > 0.0)
            slots[empty] = held[np.minimum(np.searchsorted(held, slots[empty]), held.size - 1)]
        prob = tree[slots + self._leaves] / total
        w = (size * prob) ** -self.beta(frame)
        return slots, (w / w.max()).astype(np.float32)

    def load(self, leaves: NDArray[np.float64], max_priority: float) -> None:
        if leaves.shape != (self.capacity,):
            raise InvalidValue("priorities", leaves.shape, f"expected ({self.capacity},)")
        self._tree[:] = 0.0
        self._set(np.arange(self.capacity, dtype=np.int64), leaves.astype(np.float64))
        self.max_priority = float(max_priority)

    def hash_into(self, h: hashlib._Hash) -> None:
        h.update(np.ascontiguousarray(self._tree[self._leaves : self._leaves + self.capacity])
                 .data)
        h.update(np.float64(self.max_priority).tobytes())

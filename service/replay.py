"""The replay memory (the paper's Policy Script `experiences`): a preallocated ring buffer.

Every inserted transition gets a sequence number `seq` (0, 1, 2, ... in insertion order; equal
to its frame unless transitions were quarantined) and lives in slot `seq % capacity`. The
memory holds the contiguous seq range [start, added). Adding and sampling touch O(1) and
O(batch) slots; moving the write position back (exact restore) is O(1) plus the slots that were
overwritten since, which the caller reloads from Storage blocks.

`action` is int64 indices per dimension (the DQN family) or float32 in [-1, 1] (SAC, TD3):
the learner says which. With prioritized replay (service/priorities.py) every slot also has a
priority: a written slot (added, or put back from a block or a tail) gets the largest
priority so far, a slot outside the extent 0; an exact restore then loads the checkpoint's
priorities over them (load_priorities).
"""

from __future__ import annotations

import bisect
import hashlib
from collections.abc import Iterator
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from service.errors import InvalidValue
from service.priorities import SumTree
from service.records import Transition

# Field order is part of the digest's canonical encoding and of the block file format.
FIELDS: tuple[str, ...] = (
    "obs", "action", "reward", "next_obs", "terminated", "truncated", "frame", "episode",
    "flagged",
)
Arrays = dict[str, NDArray[np.generic]]


class Batch(NamedTuple):
    obs: NDArray[np.float32]
    action: NDArray[np.int64] | NDArray[np.float32]
    reward: NDArray[np.float32]
    next_obs: NDArray[np.float32]
    terminated: NDArray[np.bool_]
    weights: NDArray[np.float32] | None = None  # importance weights (prioritized replay)
    slots: NDArray[np.int64] | None = None  # where the samples live (prioritized replay)


class ReplayMemory:
    def __init__(self, capacity: int, obs_shape: tuple[int, ...], action_dims: int,
                 block_size: int, action_dtype: type[np.generic] = np.int64,
                 priorities: SumTree | None = None) -> None:
        if capacity < 1 or capacity % block_size:
            raise InvalidValue("replay_capacity", capacity,
                               f"must be a positive multiple of block_size={block_size}")
        self.capacity = capacity
        self.block_size = block_size
        self.obs_shape = obs_shape
        self.action_dims = action_dims
        self.action_dtype = np.dtype(action_dtype)
        if priorities is not None and priorities.capacity != capacity:
            raise InvalidValue("priorities.capacity", priorities.capacity,
                               f"must equal replay_capacity={capacity}")
        self.priorities = priorities
        self._data: Arrays = {
            "obs": np.zeros((capacity, *obs_shape), np.float32),
            "action": np.zeros((capacity, action_dims), self.action_dtype),
            "reward": np.zeros(capacity, np.float32),
            "next_obs": np.zeros((capacity, *obs_shape), np.float32),
            "terminated": np.zeros(capacity, np.bool_),
            "truncated": np.zeros(capacity, np.bool_),
            "frame": np.zeros(capacity, np.int64),
            "episode": np.zeros(capacity, np.int64),
            "flagged": np.zeros(capacity, np.bool_),
        }
        self.added = 0  # seq of the next transition
        self.size = 0
        # SHA-256 of block j's slots, valid while those slots are unchanged (see hash_into)
        self._block_hashes: dict[int, bytes] = {}

    @property
    def nbytes(self) -> int:
        """Memory held by the preallocated slots."""
        return sum(v.nbytes for v in self._data.values())

    @property
    def start(self) -> int:
        """Seq of the oldest transition held."""
        return self.added - self.size

    def empty_arrays(self, n: int) -> Arrays:
        return {k: np.zeros((n, *v.shape[1:]), v.dtype) for k, v in self._data.items()}

    def next_eviction_block(self) -> int | None:
        """j of block B_j (seq [(j-1)b, jb), from 1 as in the paper) whose first transition the
        next add overwrites, else None."""
        if self.size == self.capacity and self.start % self.block_size == 0:
            return self.start // self.block_size + 1
        return None

    def first_seq_at_or_after(self, frame: int) -> int | None:
        """Seq of the oldest held transition with frame >= `frame` (frames grow with seq);
        `added` if none; None if `frame` is older than everything held."""
        fr, cap = self._data["frame"], self.capacity
        if self.size and frame < fr[self.start % cap]:
            return None
        return bisect.bisect_left(range(self.start, self.added), frame,
                                  key=lambda s: fr[s % cap]) + self.start

    def add(self, t: Transition, finite: bool | None = None) -> int:
        """Insert t, evicting the oldest transition when full; returns t's seq. `finite`: the
        caller's result of t.is_finite(), to avoid checking twice."""
        if not (t.is_finite() if finite is None else finite):
            raise InvalidValue("transition", f"frame {t.frame}",
                               "obs, next_obs and reward must be finite")
        if t.action.shape != (self.action_dims,):
            raise InvalidValue("transition.action", t.action.tolist(),
                               f"expected {self.action_dims} action values")
        i = self.added % self.capacity
        d = self._data
        d["obs"][i] = t.obs
        d["action"][i] = t.action
        d["reward"][i] = t.reward
        d["next_obs"][i] = t.next_obs
        d["terminated"][i] = t.terminated
        d["truncated"][i] = t.truncated
        d["frame"][i] = t.frame
        d["episode"][i] = t.episode
        d["flagged"][i] = t.flagged
        if self.priorities is not None:
            self.priorities.set_new(i, i + 1)
        self.added += 1
        if self.size < self.capacity:
            self.size += 1
        return self.added - 1

    def sample(self, batch_size: int, rng: np.random.Generator, frame: int = 0,
               below_seq: int | None = None) -> Batch:
        """Uniform over the held transitions (those before seq `below_seq` if given), or by
        priority (`frame` anneals beta)."""
        held = self.size if below_seq is None else min(self.size, below_seq - self.start)
        if held <= 0:
            raise InvalidValue("batch_size", batch_size, "cannot sample an empty replay memory")
        d = self._data
        if self.priorities is None:
            idx = (self.start + rng.integers(0, held, size=batch_size)) % self.capacity
            return Batch(d["obs"][idx], d["action"][idx], d["reward"][idx], d["next_obs"][idx],
                         d["terminated"][idx])
        if below_seq is not None:
            raise InvalidValue("below_seq", below_seq, "prioritized sampling takes all held")
        idx, weights = self.priorities.sample(batch_size, self.size, rng, frame)
        return Batch(d["obs"][idx], d["action"][idx], d["reward"][idx], d["next_obs"][idx],
                     d["terminated"][idx], weights, idx)

    def update_priorities(self, batch: Batch, td_abs: NDArray[np.floating] | None) -> None:
        """After an update on `batch`: its samples' new priorities (no-op when uniform)."""
        if self.priorities is None or batch.slots is None:
            return
        if td_abs is None:
            raise InvalidValue("td_abs", None, "a prioritized batch needs its |TD errors|")
        self.priorities.update(batch.slots, td_abs)

    def load_priorities(self, leaves: NDArray[np.float64], max_priority: float) -> None:
        """An exact restore or reopen: the checkpoint's priorities, bit for bit."""
        if self.priorities is None:
            raise InvalidValue("priorities", "stored", "this replay memory is not prioritized")
        self.priorities.load(leaves, max_priority)

    def _segments(self, lo: int, hi: int) -> Iterator[tuple[int, int, int]]:
        """(slot_lo, slot_hi, offset into [lo, hi)) for seq range [lo, hi), at most two."""
        if not 0 <= hi - lo <= self.capacity:
            raise InvalidValue("seq range", (lo, hi), f"longer than capacity {self.capacity}")
        offset = 0
        while lo + offset < hi:
            s = (lo + offset) % self.capacity
            n = min(self.capacity - s, hi - lo - offset)
            yield s, s + n, offset
            offset += n

    def holds(self, lo: int, hi: int) -> bool:
        return self.start <= lo <= hi <= self.added

    def export(self, lo: int, hi: int) -> Arrays:
        """Copies of the transitions with seq in [lo, hi), which must be held."""
        if not self.holds(lo, hi):
            raise InvalidValue("seq range", (lo, hi),
                               f"not held (memory holds [{self.start}, {self.added}))")
        out = self.empty_arrays(hi - lo)
        for s0, s1, off in self._segments(lo, hi):
            for k, v in self._data.items():
                out[k][off : off + s1 - s0] = v[s0:s1]
        return out

    def any_flagged(self, lo: int, hi: int) -> bool:
        """Whether a held transition with seq in [lo, hi) carries a detector finding."""
        flagged = self._data["flagged"]
        return any(flagged[s0:s1].any() for s0, s1, _ in self._segments(lo, hi))

    def write(self, lo: int, arrays: Arrays) -> None:
        """Put transitions (seq lo, lo+1, ...) into their slots; extent is set separately."""
        n = len(arrays["frame"])
        if arrays["action"].dtype != self.action_dtype:
            raise InvalidValue("block action dtype", str(arrays["action"].dtype),
                               f"this replay memory stores {self.action_dtype} actions")
        b = self.block_size
        for j in range(lo // b + 1, (lo + n - 1) // b + 2):
            self._block_hashes.pop(j, None)
        for s0, s1, off in self._segments(lo, lo + n):
            for k, v in self._data.items():
                v[s0:s1] = arrays[k][off : off + s1 - s0]
            if self.priorities is not None:
                self.priorities.set_new(s0, s1)

    def mark_dead_ends(self, seqs: list[int]) -> None:
        """Rewrite held transitions as dead ends (reward 0, terminated, flagged): a glitch
        found after it was stored (service/audit/check.py, repair). Their blocks' cached hashes go,
        so the digest covers the rewritten rows."""
        d, b = self._data, self.block_size
        for seq in seqs:
            if not self.holds(seq, seq + 1):
                raise InvalidValue("seq", seq,
                                   f"not held (memory holds [{self.start}, {self.added}))")
            i = seq % self.capacity
            d["reward"][i], d["terminated"][i] = 0.0, True
            d["truncated"][i], d["flagged"][i] = False, True
            self._block_hashes.pop(seq // b + 1, None)

    def set_extent(self, start: int, added: int) -> None:
        """Declare that slots now hold seq [start, added) (the caller has written them)."""
        if not 0 <= start <= added or added - start > self.capacity:
            raise InvalidValue("replay extent", (start, added),
                               f"must be 0 <= start <= added, span <= {self.capacity}")
        self.added, self.size = added, added - start
        if self.priorities is not None:
            held = np.zeros(self.capacity, np.bool_)
            for s0, s1, _ in self._segments(start, added):
                held[s0:s1] = True
            self.priorities.clear(held)
        b = self.block_size
        self._block_hashes = {j: v for j, v in self._block_hashes.items() if j * b <= added}

    def frames(self) -> NDArray[np.int64]:
        fr = self._data["frame"]
        return np.concatenate([fr[s0:s1] for s0, s1, _ in self._segments(self.start, self.added)]
                              or [fr[:0]])

    def frame_window(self) -> tuple[int, int] | None:
        """Frames of the oldest and newest transitions held, None when empty."""
        if not self.size:
            return None
        fr = self._data["frame"]
        return int(fr[self.start % self.capacity]), int(fr[(self.added - 1) % self.capacity])

    def layout(self) -> dict[str, object]:
        """The memory's format, as the digest covers it: each field's dtype and row shape,
        and whether it keeps priorities."""
        return {"fields": {k: [str(self._data[k].dtype), list(self._data[k].shape[1:])]
                           for k in FIELDS},
                "prioritized": self.priorities is not None}

    def hash_into(self, h: hashlib._Hash, cached: bool = True) -> None:
        """Feed the held transitions into h, oldest first: the extent, then one SHA-256 per
        block-aligned piece (field by field). Whole blocks' hashes are cached, so a digest
        costs O(capacity / block_size + block_size); `cached=False` recomputes every piece
        from the slots (the two give the same result while the cache is right)."""
        h.update(np.array([self.start, self.added], np.int64).tobytes())
        b = self.block_size
        lo = self.start
        while lo < self.added:
            j = lo // b + 1
            hi = min(j * b, self.added)
            whole = lo == (j - 1) * b and hi == j * b
            if whole and cached and j in self._block_hashes:
                h.update(self._block_hashes[j])
                lo = hi
                continue
            piece = self._piece_hash(lo, hi)
            if whole:
                self._block_hashes[j] = piece
            h.update(piece)
            lo = hi

    def _piece_hash(self, lo: int, hi: int) -> bytes:
        ph = hashlib.sha256()
        for k in FIELDS:
            v = self._data[k]
            for s0, s1, _ in self._segments(lo, hi):
                ph.update(np.ascontiguousarray(v[s0:s1]).data)
        return ph.digest()

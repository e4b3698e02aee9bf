"""Keeping a run's capsules: each one the guard finishes goes to the run's storage."""

from __future__ import annotations

from detectors import PhysicsGuard
from service.storage import Storage
from service.storage.capsules import put_capsule


def keep_finished(storage: Storage, guard: PhysicsGuard, keep: int) -> int:
    """Queue the capsules `guard` finished since the last call for the next commit, which
    writes the newest `keep` (the retention after it keeps the newest `keep` of all); how
    many were finished."""
    done = guard.take_capsules()
    for capsule in done:
        put_capsule(storage, capsule, keep)
    return len(done)

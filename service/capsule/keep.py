"""Keeping a run's capsules: each one the guard finishes is written to the run's storage."""

from __future__ import annotations

from detectors import PhysicsGuard
from service.storage import Storage
from service.storage.capsules import put_capsule


def keep_finished(storage: Storage, guard: PhysicsGuard) -> int:
    """Write the capsules `guard` finished since the last call (rows with the next commit;
    the retention after it keeps the newest); how many."""
    done = guard.take_capsules()
    for capsule in done:
        put_capsule(storage, capsule)
    return len(done)

"""RestoreReport: what one restore did, as stored and shown. Its own module so that readers of
the records (the API, `simguard runs`) do not import the restore engine, and torch with it."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RestoreReport:
    id: int
    mode: str
    reason: str
    violation_id: int | None
    target_frame: int
    checkpoint_frame: int | None  # exact mode
    case: int | None  # paper mode
    frame_before: int
    frame_after: int
    frames_discarded: int
    quarantined: int
    weights_source: str
    seconds: float  # until the commit began (the commit itself is one fsynced transaction)
    reseed: int

"""A run's history as typed records: its progress, and the violations its store recorded (read
by service/storage/queries.py, never written here)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from detectors import Violation

if TYPE_CHECKING:  # the learner's modules import torch; this module stays light
    from service.learner.base import UpdateImpl


@dataclass(frozen=True)
class Progress:
    """Where a run stands now, as a supervisor reports it."""

    frame: int
    episodes: int
    updates: int
    last_return: float | None  # of the newest finished episode
    loss: float | None
    epsilon: float
    replay_window: tuple[int, int] | None  # oldest and newest frame held
    replay_size: int
    replay_capacity: int
    episode_ended: bool  # the newest step ended its episode (or began none yet)
    update_impl: UpdateImpl  # which implementation runs the learner's update


@dataclass(frozen=True)
class StoredViolation:
    id: int
    episode: int
    action: str  # the on_violation policy applied: rollback, quarantine or alert
    restore_id: int | None  # the restore that discarded its frame, if any
    violation: Violation

    @property
    def frame(self) -> int:
        return self.violation.frame

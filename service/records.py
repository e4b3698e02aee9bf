"""Transition: the typed record one env step produces. It travels unchanged from the step loop
into the replay memory, Storage (blocks, quarantine) and the API."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from detectors import Violation


@dataclass(frozen=True, slots=True)
class Transition:
    """(obs, action, reward, next_obs, terminated, truncated) plus where it sits in the run.

    `action` is what the learner stored, not the command sent to the env: the discrete index
    per action dimension (the DQN family) or a float32 vector in [-1, 1] (SAC, TD3; the
    learner's to_env rescales it); `violations` are the guard's findings for this step.
    """

    obs: NDArray[np.float32]
    action: NDArray[np.int64] | NDArray[np.float32]
    reward: float
    next_obs: NDArray[np.float32]
    terminated: bool
    truncated: bool
    frame: int
    episode: int
    violations: tuple[Violation, ...] = field(default_factory=tuple)

    @property
    def flagged(self) -> bool:
        return bool(self.violations)

    def is_finite(self) -> bool:
        return bool(np.isfinite(self.obs).all() and np.isfinite(self.next_obs).all()
                    and np.isfinite(self.reward))


@dataclass(frozen=True)
class RepairReport:
    """What an audit's repair did: the frames rewritten as dead ends in the replay memory,
    the glitched frames it no longer holds (left alone), and the checkpoints dropped."""

    rewritten: tuple[int, ...]
    not_held: tuple[int, ...]
    checkpoints_dropped: tuple[int, ...]

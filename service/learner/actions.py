"""Action discretisation: the Q-network always picks one of `bins` indices per action dimension.

Discrete(n) is one dimension with n bins. A Box is discretised per dimension into `action_bins`
evenly spaced values from low to high, which a factorised (branching) Q-head scores one
dimension at a time, so the output grows with dims * bins, not bins ** dims.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from service.errors import InvalidValue


@dataclass(frozen=True)
class ActionCodec:
    dims: int
    bins: int
    low: NDArray[np.float64] | None = None  # None: a Discrete space
    high: NDArray[np.float64] | None = None
    start: int = 0
    dtype: type = np.float32

    @classmethod
    def for_space(cls, space: gym.Space, action_bins: int) -> ActionCodec:
        if isinstance(space, gym.spaces.Discrete):
            return cls(dims=1, bins=int(space.n), start=int(space.start))
        if isinstance(space, gym.spaces.Box):
            low, high = space.low.astype(np.float64).ravel(), space.high.astype(np.float64).ravel()
            if not (np.isfinite(low).all() and np.isfinite(high).all()):
                raise InvalidValue("action_space", str(space), "a Box must have finite bounds")
            return cls(dims=low.size, bins=action_bins, low=low, high=high,
                       dtype=space.dtype)
        raise InvalidValue("action_space", str(space), "only Discrete and Box are supported")

    def to_env(self, index: NDArray[np.int64]) -> int | NDArray[np.floating]:
        """The env action for one index per dimension."""
        if self.low is None:
            return int(index[0]) + self.start
        frac = index / (self.bins - 1)
        return (self.low + frac * (self.high - self.low)).astype(self.dtype)


def unscale(low: NDArray[np.float64], high: NDArray[np.float64], dtype: type
            ) -> Callable[[np.ndarray], NDArray[np.floating]]:
    """A stored continuous action in [-1, 1] (SAC, TD3) to the env's [low, high]."""
    def to_env(action: np.ndarray) -> NDArray[np.floating]:
        return (low + 0.5 * (action + 1.0) * (high - low)).astype(dtype)

    return to_env


def env_action_map(algo: str, codec: ActionCodec
                   ) -> Callable[[np.ndarray], int | NDArray[np.floating]]:
    """What a stored action means to the env for a run of `algo`: bin indices (the DQN
    family) or a vector in [-1, 1] (SAC, TD3). The learners and a re-simulation (audit) use
    this one mapping, so a replayed step is the step the run took."""
    if algo in ("sac", "td3"):
        if codec.low is None or codec.high is None:
            raise InvalidValue("algo", algo, "needs a Box action space")
        return unscale(codec.low, codec.high, codec.dtype)
    return codec.to_env

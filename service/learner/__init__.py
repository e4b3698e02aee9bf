"""The learners behind one interface (base.Learner): the DQN family (dqn.py, with noisy nets
as an option) for Discrete and binned Box actions, SAC (sac.py) and TD3 (td3.py) for Box
actions. `make_learner` picks one from the config."""

from __future__ import annotations

import torch

from service.config import RunConfig
from service.learner.actions import ActionCodec, env_action_map
from service.learner.base import Learner, UpdateResult
from service.learner.dqn import DQNLearner
from service.learner.networks import QNetwork
from service.learner.sac import SACLearner
from service.learner.td3 import TD3Learner


def make_learner(config: RunConfig, obs_dim: int, codec: ActionCodec,
                 generator: torch.Generator, native_update: bool = True) -> Learner:
    """`native_update=False`: SAC and TD3 run their Python update even where the native one
    builds (service/learner/native)."""
    if config.algo == "sac":
        return SACLearner(config, obs_dim, codec, generator, native_update)
    if config.algo == "td3":
        return TD3Learner(config, obs_dim, codec, generator, native_update)
    return DQNLearner(config, obs_dim, codec, generator)


__all__ = [
    "ActionCodec",
    "DQNLearner",
    "Learner",
    "QNetwork",
    "SACLearner",
    "TD3Learner",
    "UpdateResult",
    "env_action_map",
    "make_learner",
]

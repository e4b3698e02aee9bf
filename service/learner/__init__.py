"""The learner: Q-networks, the DQN-family update and action discretisation."""

from service.learner.actions import ActionCodec
from service.learner.dqn import Learner
from service.learner.networks import QNetwork

__all__ = ["ActionCodec", "Learner", "QNetwork"]

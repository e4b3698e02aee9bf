"""What SAC and TD3 share: Box actions in [-1, 1] (the replay memory stores them so, the env
gets them rescaled to its bounds), uniform random actions until `learning_starts` (SB3's
warm-up), twin critics with Polyak-averaged targets, and the critic's regression onto y with
optional importance weights."""

from __future__ import annotations

import numpy as np
import torch
from numpy.typing import NDArray

from service.config import RunConfig
from service.errors import InvalidValue
from service.learner.ac_networks import CriticEnsemble
from service.learner.actions import ActionCodec, env_action_map
from service.learner.optim import FusedAdam


def box_bounds(config: RunConfig, codec: ActionCodec
               ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    if codec.low is None or codec.high is None:
        raise InvalidValue("algo", config.algo,
                           f"needs a Box action space; {config.env_id} has a Discrete one "
                           f"(use dqn, double_dqn or dueling_dqn)")
    return codec.low, codec.high


class BoxActions:
    def __init__(self, config: RunConfig, codec: ActionCodec) -> None:
        self.low, self.high = box_bounds(config, codec)
        self.action_dims = codec.dims
        self.to_env = env_action_map(config.algo, codec)
        self.learning_starts = config.learning_starts

    def random(self, rng: np.random.Generator) -> np.ndarray:
        return rng.uniform(-1.0, 1.0, self.action_dims).astype(np.float32)

    def warming_up(self, step: int) -> bool:
        return step < self.learning_starts


def polyak(target: torch.nn.Module, source: torch.nn.Module, tau: float) -> None:
    """target <- (1 - tau) target + tau source, one fused call over all parameters."""
    with torch.no_grad():
        torch._foreach_lerp_(list(target.parameters()), list(source.parameters()), tau)


def critic_loss(q: torch.Tensor, y: torch.Tensor, weights: np.ndarray | None
                ) -> tuple[torch.Tensor, NDArray[np.float32] | None]:
    """SB3's 0.5 * sum over critics of MSE(Q_k, y); with importance weights, each sample's
    squared error is weighted. Returns the loss and mean |Q_k - y| per sample when weighted."""
    err = q - y.unsqueeze(0)
    if weights is None:
        return 0.5 * err.pow(2).mean(dim=1).sum(), None
    w = torch.from_numpy(weights)
    return 0.5 * (err.pow(2) * w).mean(dim=1).sum(), err.detach().abs().mean(dim=0).numpy()


class NativeCritics:
    """What the native update (service/learner/native) needs of the twin critics: their
    stacked layers and their targets', gradient buffers of the same shapes (it writes each
    member's gradients into its slice), and the optimizer's parameters with the buffers and
    Adam's moments in the optimizer's order. The buffers are this object's; the rest is read
    from the networks and the optimizer at each call, since loading a checkpoint replaces the
    moments."""

    def __init__(self, critic: CriticEnsemble, target: CriticEnsemble,
                 optim: FusedAdam) -> None:
        self.critic, self.target, self.optim = critic, target, optim
        self.weight_grads = [torch.zeros_like(w) for w in critic.weights]
        self.bias_grads = [torch.zeros_like(b) for b in critic.biases]
        by_param = dict(zip(map(id, [*critic.weights, *critic.biases]),
                            [*self.weight_grads, *self.bias_grads], strict=True))
        self.ordered_grads = [by_param[id(p)] for p in optim.params]

    def args(self) -> tuple[object, ...]:
        """cw, cb, cwt, cbt, gw, gb, critic_params, critic_grads, m, v, s (update.cpp)."""
        return (list(self.critic.weights), list(self.critic.biases),
                list(self.target.weights), list(self.target.biases), self.weight_grads,
                self.bias_grads, self.optim.params, self.ordered_grads, *self.optim.moments())

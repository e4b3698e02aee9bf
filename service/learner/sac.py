"""Soft Actor-Critic (Haarnoja et al. 2018), the update written out as SB3's SAC.train:

1. a ~ pi(s) (reparameterised); with automatic tuning, log alpha steps on
   -(log alpha * (log pi(a|s) + H_target)), H_target = -dims, alpha read before that step;
2. y = r + gamma (1 - terminated) (min_k Q'_k(s', a') - alpha log pi(a'|s')), a' ~ pi(s');
   both critics regress onto y (0.5 * sum of MSEs);
3. the actor minimises alpha log pi(a|s) - min_k Q_k(s, a) (critic weights frozen for it);
4. the target critics move tau towards the critics.

Every noise draw comes from the run's torch generator (a checkpoint holds its state). The update
runs in C++ where service/learner/native builds (`backend` says which runs;
`native_update=False` forces this file's Python update, the reference the native one is
tested against).
"""

from __future__ import annotations

import math
from types import ModuleType

import numpy as np
import torch

from service.config import RunConfig
from service.learner import native
from service.learner.ac_networks import CriticEnsemble, GaussianActor
from service.learner.actions import ActionCodec
from service.learner.actor_critic import BoxActions, NativeCritics, critic_loss, polyak
from service.learner.base import (
    UpdateImpl,
    UpdateResult,
    load_optim,
    module_tensors,
    optim_tensors,
    part,
    scaled_reward,
)
from service.learner.optim import FusedAdam
from service.replay import Batch


class SACLearner:
    action_dtype = np.float32

    def __init__(self, config: RunConfig, obs_dim: int, codec: ActionCodec,
                 generator: torch.Generator, native_update: bool = True) -> None:
        self.config = config
        self.box = BoxActions(config, codec)
        self.action_dims = n = codec.dims
        self.generator = generator
        hidden = config.hidden_sizes
        self.actor = GaussianActor(obs_dim, n, hidden, generator)
        self.critic = CriticEnsemble(2, obs_dim, n, hidden, generator)
        self.critic_target = CriticEnsemble(2, obs_dim, n, hidden, generator)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        self.auto_entropy = config.ent_coef is None
        init = 1.0 if config.ent_coef is None else config.ent_coef
        self.log_alpha = torch.nn.Parameter(torch.tensor([math.log(init)]),
                                            requires_grad=self.auto_entropy)
        self.target_entropy = -float(n)
        lr = config.lr
        self.actor_optim = FusedAdam(self.actor.parameters(), lr)
        self.critic_optim = FusedAdam(self.critic.parameters(), lr)
        self.alpha_optim = FusedAdam([self.log_alpha], lr)
        self.policy = self.actor.numpy_policy()
        self.updates = 0
        self.backend = native.Backend(native_update)
        self._native_critics = NativeCritics(self.critic, self.critic_target, self.critic_optim)

    def epsilon(self, step: int) -> float:
        return 0.0

    def act(self, obs: np.ndarray, step: int, rng: np.random.Generator,
            explore: bool = True) -> np.ndarray:
        if not explore:
            return self.policy(obs, None)
        if self.box.warming_up(step):
            return self.box.random(rng)
        return self.policy(obs, rng)

    def to_env(self, action: np.ndarray) -> np.ndarray:
        return self.box.to_env(action)

    def sync_target(self) -> None:
        """Soft updates happen in `update`."""

    def update_impl(self) -> UpdateImpl:
        return UpdateImpl(self.backend.name, self.backend.reason)

    def update(self, batch: Batch) -> UpdateResult:
        obs, next_obs = torch.from_numpy(batch.obs), torch.from_numpy(batch.next_obs)
        action = torch.from_numpy(batch.action)
        reward = scaled_reward(batch, self.config.reward_scale)
        not_done = 1.0 - torch.from_numpy(batch.terminated).float()
        gen, cfg = self.generator, self.config
        module = self.backend.module()
        if module is not None:
            return self._native_update(module, obs, action, next_obs, reward, not_done,
                                       batch.weights)

        pi, log_pi = self.actor.sample(obs, gen)
        alpha = self.log_alpha.detach().exp()
        if self.auto_entropy:
            alpha_loss = -(self.log_alpha * (log_pi.detach() + self.target_entropy)).mean()
            self.alpha_optim.minimize(alpha_loss)

        with torch.no_grad():
            next_pi, next_log_pi = self.actor.sample(next_obs, gen)
            next_q = self.critic_target(next_obs, next_pi).min(dim=0).values
            y = reward + cfg.gamma * not_done * (next_q - alpha * next_log_pi)
        q_loss, td_abs = critic_loss(self.critic(obs, action), y, batch.weights)
        self.critic_optim.minimize(q_loss)

        # the actor's loss goes through the critics; minimize differentiates it with respect
        # to the actor's weights only (dQ/da, never dQ/dweights)
        q_pi = self.critic(obs, pi).min(dim=0).values
        actor_loss = (alpha * log_pi - q_pi).mean()
        self.actor_optim.minimize(actor_loss)

        polyak(self.critic_target, self.critic, cfg.tau)
        self.updates += 1
        return UpdateResult(float(q_loss.detach()), td_abs)

    def _native_update(self, module: ModuleType, obs: torch.Tensor, action: torch.Tensor,
                       next_obs: torch.Tensor, reward: torch.Tensor, not_done: torch.Tensor,
                       weights: np.ndarray | None) -> UpdateResult:
        cfg = self.config
        # actor.sample's two draws, in the Python update's order
        noise = torch.randn(action.shape, generator=self.generator)
        next_noise = torch.randn(action.shape, generator=self.generator)
        # a fixed entropy coefficient has no Adam state (as in the Python update)
        alpha_moments = self.alpha_optim.moments() if self.auto_entropy else ([], [], [])
        loss, td_abs = module.sac_update(
            obs, action, next_obs, reward, not_done, noise, next_noise,
            None if weights is None else torch.from_numpy(weights), self.actor_optim.params,
            self.log_alpha.data, self.auto_entropy, self.target_entropy,
            *self._native_critics.args(), *self.actor_optim.moments(),
            *alpha_moments, cfg.gamma, cfg.tau,
            float(self.actor_optim.torch_adam.param_groups[0]["lr"]))
        self.updates += 1
        return UpdateResult(loss, None if td_abs is None else td_abs.numpy())

    # --- state ------------------------------------------------------------------------------

    def policy_tensors(self) -> dict[str, torch.Tensor]:
        """W_j: actor, both critics, their targets and the entropy coefficient."""
        return (module_tensors("actor.", self.actor) | module_tensors("critic.", self.critic)
                | module_tensors("critic_target.", self.critic_target)
                | {"log_alpha": self.log_alpha.detach().clone()})

    def load_policy(self, tensors: dict[str, torch.Tensor]) -> None:
        self.actor.load_state_dict(part(tensors, "actor."))
        self.critic.load_state_dict(part(tensors, "critic."))
        self.critic_target.load_state_dict(part(tensors, "critic_target."))
        with torch.no_grad():
            self.log_alpha.copy_(tensors["log_alpha"])

    def tensors(self) -> dict[str, torch.Tensor]:
        return ({f"online.{k}": v for k, v in self.policy_tensors().items()}
                | optim_tensors("optim.actor.", self.actor_optim.torch_adam)
                | optim_tensors("optim.critic.", self.critic_optim.torch_adam)
                | optim_tensors("optim.alpha.", self.alpha_optim.torch_adam))

    def load_tensors(self, tensors: dict[str, torch.Tensor], updates: int) -> None:
        self.load_policy(part(tensors, "online."))
        load_optim(self.actor_optim.torch_adam, part(tensors, "optim.actor."))
        load_optim(self.critic_optim.torch_adam, part(tensors, "optim.critic."))
        load_optim(self.alpha_optim.torch_adam, part(tensors, "optim.alpha."))
        self.updates = updates

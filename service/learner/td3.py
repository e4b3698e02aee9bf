"""TD3 (Fujimoto et al. 2018), the update written out as SB3's TD3.train:

1. y = r + gamma (1 - terminated) min_k Q'_k(s', clip(mu'(s') + clip(N(0, target_noise),
   -noise_clip, noise_clip), -1, 1)) (target policy smoothing); both critics regress onto y;
2. every `policy_delay` updates: the actor maximises Q_1(s, mu(s)), then the target actor and
   target critics move tau towards theirs.

Acting: clip(mu(s) + N(0, action_noise), -1, 1) with the exploration generator; the noise of
the update comes from the run's torch generator. The update runs in C++ where
service/learner/native builds (`backend` says which runs; `native_update=False` forces
this file's Python update, the reference the native one is tested against).
"""

from __future__ import annotations

from types import ModuleType

import numpy as np
import torch

from service.config import RunConfig
from service.learner import native
from service.learner.ac_networks import CriticEnsemble, DeterministicActor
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


class TD3Learner:
    action_dtype = np.float32

    def __init__(self, config: RunConfig, obs_dim: int, codec: ActionCodec,
                 generator: torch.Generator, native_update: bool = True) -> None:
        self.config = config
        self.box = BoxActions(config, codec)
        self.action_dims = n = codec.dims
        self.generator = generator
        hidden = config.hidden_sizes
        self.actor = DeterministicActor(obs_dim, n, hidden, generator)
        self.actor_target = DeterministicActor(obs_dim, n, hidden, generator)
        self.actor_target.load_state_dict(self.actor.state_dict())
        self.actor_target.requires_grad_(False)
        self.critic = CriticEnsemble(2, obs_dim, n, hidden, generator)
        self.critic_target = CriticEnsemble(2, obs_dim, n, hidden, generator)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        self.actor_optim = FusedAdam(self.actor.parameters(), config.lr)
        self.critic_optim = FusedAdam(self.critic.parameters(), config.lr)
        self.policy = self.actor.numpy_policy()
        self.updates = 0
        self.backend = native.Backend(native_update)
        self._native_critics = NativeCritics(self.critic, self.critic_target, self.critic_optim)

    def epsilon(self, step: int) -> float:
        return 0.0

    def act(self, obs: np.ndarray, step: int, rng: np.random.Generator,
            explore: bool = True) -> np.ndarray:
        if not explore:
            return self.policy(obs).astype(np.float32)
        if self.box.warming_up(step):
            return self.box.random(rng)
        noisy = self.policy(obs) + self.config.action_noise * rng.standard_normal(
            self.action_dims)
        return np.clip(noisy, -1.0, 1.0).astype(np.float32)

    def to_env(self, action: np.ndarray) -> np.ndarray:
        return self.box.to_env(action)

    def sync_target(self) -> None:
        """Soft updates happen in `update`."""

    def update_impl(self) -> UpdateImpl:
        return UpdateImpl(self.backend.name, self.backend.reason)

    def update(self, batch: Batch) -> UpdateResult:
        cfg = self.config
        obs, next_obs = torch.from_numpy(batch.obs), torch.from_numpy(batch.next_obs)
        action = torch.from_numpy(batch.action)
        reward = scaled_reward(batch, cfg.reward_scale)
        not_done = 1.0 - torch.from_numpy(batch.terminated).float()
        self.updates += 1
        with torch.no_grad():
            noise = torch.randn(action.shape, generator=self.generator) * cfg.target_noise
            noise = noise.clamp(-cfg.noise_clip, cfg.noise_clip)
        module = self.backend.module()
        if module is not None:
            return self._native_update(module, obs, action, next_obs, reward, not_done,
                                       noise, batch.weights)
        with torch.no_grad():
            next_action = (self.actor_target(next_obs) + noise).clamp(-1.0, 1.0)
            next_q = self.critic_target(next_obs, next_action).min(dim=0).values
            y = reward + cfg.gamma * not_done * next_q
        q_loss, td_abs = critic_loss(self.critic(obs, action), y, batch.weights)
        self.critic_optim.minimize(q_loss)
        if self.updates % cfg.policy_delay == 0:
            # through the first critic; differentiated with respect to the actor's weights only
            actor_loss = -self.critic(obs, self.actor(obs), members=1)[0].mean()
            self.actor_optim.minimize(actor_loss)
            polyak(self.critic_target, self.critic, cfg.tau)
            polyak(self.actor_target, self.actor, cfg.tau)
        return UpdateResult(float(q_loss.detach()), td_abs)

    def _native_update(self, module: ModuleType, obs: torch.Tensor, action: torch.Tensor,
                       next_obs: torch.Tensor, reward: torch.Tensor, not_done: torch.Tensor,
                       noise: torch.Tensor, weights: np.ndarray | None) -> UpdateResult:
        cfg = self.config
        actor_step = self.updates % cfg.policy_delay == 0
        loss, td_abs = module.td3_update(
            obs, action, next_obs, reward, not_done, noise,
            None if weights is None else torch.from_numpy(weights),
            self.actor_optim.params, list(self.actor_target.parameters()),
            *self._native_critics.args(), *self.actor_optim.moments(), actor_step, cfg.gamma,
            cfg.tau, float(self.actor_optim.torch_adam.param_groups[0]["lr"]))
        return UpdateResult(loss, None if td_abs is None else td_abs.numpy())

    # --- state ------------------------------------------------------------------------------

    def policy_tensors(self) -> dict[str, torch.Tensor]:
        """W_j: actor, both critics and their targets."""
        return (module_tensors("actor.", self.actor)
                | module_tensors("actor_target.", self.actor_target)
                | module_tensors("critic.", self.critic)
                | module_tensors("critic_target.", self.critic_target))

    def load_policy(self, tensors: dict[str, torch.Tensor]) -> None:
        self.actor.load_state_dict(part(tensors, "actor."))
        self.actor_target.load_state_dict(part(tensors, "actor_target."))
        self.critic.load_state_dict(part(tensors, "critic."))
        self.critic_target.load_state_dict(part(tensors, "critic_target."))

    def tensors(self) -> dict[str, torch.Tensor]:
        return ({f"online.{k}": v for k, v in self.policy_tensors().items()}
                | optim_tensors("optim.actor.", self.actor_optim.torch_adam)
                | optim_tensors("optim.critic.", self.critic_optim.torch_adam))

    def load_tensors(self, tensors: dict[str, torch.Tensor], updates: int) -> None:
        self.load_policy(part(tensors, "online."))
        load_optim(self.actor_optim.torch_adam, part(tensors, "optim.actor."))
        load_optim(self.critic_optim.torch_adam, part(tensors, "optim.critic."))
        self.updates = updates

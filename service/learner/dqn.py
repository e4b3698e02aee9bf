"""The DQN family's update, written out like CleanRL's: one function of a batch.

- dqn:         y = r + gamma * (1 - terminated) * max_a' Q_target(s', a')
- double_dqn:  y = r + gamma * (1 - terminated) * Q_target(s', argmax_a' Q_online(s', a'))
- dueling_dqn: the double_dqn target on a dueling network (as in Wang et al. 2016).

With several action dimensions (a branching head) the bootstrap term is the mean over branches
of each branch's value (Tavakoli et al. 2018), and every branch regresses onto the same y.
Truncated transitions bootstrap: only `terminated` stops the return.

Options: `noisy` (NoisyLinear layers; both networks draw new noise before every update, and
acting uses the online network's noise of the latest update) and prioritized replay (the
per-sample loss is weighted by the batch's importance weights; |TD error| is the mean over
branches of |Q - y|).
"""

from __future__ import annotations

import numpy as np
import torch
from torch.nn import functional

from service.config import RunConfig
from service.learner.actions import ActionCodec
from service.learner.base import (
    UpdateImpl,
    UpdateResult,
    load_optim,
    module_tensors,
    optim_tensors,
    part,
    scaled_reward,
)
from service.learner.networks import QNetwork
from service.learner.optim import FusedAdam
from service.replay import Batch


class DQNLearner:
    action_dtype = np.int64

    def __init__(self, config: RunConfig, obs_dim: int, codec: ActionCodec,
                 generator: torch.Generator) -> None:
        self.config = config
        self.codec = codec
        self.action_dims = codec.dims
        self.double = config.algo != "dqn"
        dueling = config.algo == "dueling_dqn"
        sigma0 = config.noisy_sigma0 if config.noisy else None
        self.generator = generator if config.noisy else None
        self.online = QNetwork(obs_dim, codec.dims, codec.bins, config.hidden_sizes, dueling,
                               generator, sigma0)
        self.target = QNetwork(obs_dim, codec.dims, codec.bins, config.hidden_sizes, dueling,
                               generator, sigma0)
        self.target.load_state_dict(self.online.state_dict())
        self.target.requires_grad_(False)
        self.optimizer = FusedAdam(self.online.parameters(), config.lr)
        self.greedy = self.online.numpy_greedy()
        self._loss = functional.smooth_l1_loss if config.loss == "huber" else functional.mse_loss
        self.updates = 0

    def epsilon(self, step: int) -> float:
        c = self.config
        frac = min(1.0, step / c.epsilon_decay_frames)
        return c.epsilon_start + frac * (c.epsilon_end - c.epsilon_start)

    def act(self, obs: np.ndarray, step: int, rng: np.random.Generator,
            explore: bool = True) -> np.ndarray:
        """epsilon-greedy: one random draw decides, a second picks the random action."""
        if explore and rng.random() < self.epsilon(step):
            return rng.integers(0, self.codec.bins, size=self.codec.dims, dtype=np.int64)
        return self.greedy(obs)

    def to_env(self, action: np.ndarray) -> int | np.ndarray:
        return self.codec.to_env(action)

    def update_impl(self) -> UpdateImpl:
        return UpdateImpl("python", "")

    def update(self, batch: Batch) -> UpdateResult:
        if self.generator is not None:
            self.online.reset_noise(self.generator)
            self.target.reset_noise(self.generator)
        obs = torch.from_numpy(batch.obs)
        next_obs = torch.from_numpy(batch.next_obs)
        action = torch.from_numpy(batch.action).unsqueeze(-1)
        reward = scaled_reward(batch, self.config.reward_scale)
        not_done = 1.0 - torch.from_numpy(batch.terminated).float()
        with torch.no_grad():
            q_next = self.target(next_obs)
            if self.double:
                best = self.online(next_obs).argmax(dim=-1, keepdim=True)
                bootstrap = q_next.gather(-1, best).squeeze(-1)
            else:
                bootstrap = q_next.max(dim=-1).values
            y = reward + self.config.gamma * not_done * bootstrap.mean(dim=1)
        q = self.online(obs).gather(-1, action).squeeze(-1)
        target = y.unsqueeze(1).expand_as(q)
        td_abs = None
        if batch.weights is None:
            loss = self._loss(q, target)
        else:
            per_sample = self._loss(q, target, reduction="none").mean(dim=1)
            loss = (torch.from_numpy(batch.weights) * per_sample).mean()
            td_abs = (q - target).detach().abs().mean(dim=1).numpy()
        self.optimizer.minimize(loss, self.config.max_grad_norm)
        self.updates += 1
        return UpdateResult(float(loss.detach()), td_abs)

    def sync_target(self) -> None:
        self.target.load_state_dict(self.online.state_dict())

    # --- state for checkpoints: plain tensors only, so safetensors can hold them -------------

    def policy_tensors(self) -> dict[str, torch.Tensor]:
        """W_j: the online network (the target follows it at the next sync)."""
        return module_tensors("", self.online)

    def load_policy(self, tensors: dict[str, torch.Tensor]) -> None:
        self.online.load_state_dict(tensors)

    def tensors(self) -> dict[str, torch.Tensor]:
        return (module_tensors("online.", self.online) | module_tensors("target.", self.target)
                | optim_tensors("optim.", self.optimizer.torch_adam))

    def load_tensors(self, tensors: dict[str, torch.Tensor], updates: int) -> None:
        self.online.load_state_dict(part(tensors, "online."))
        self.target.load_state_dict(part(tensors, "target."))
        load_optim(self.optimizer.torch_adam, part(tensors, "optim."))
        self.updates = updates

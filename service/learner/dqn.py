"""The DQN family's update, written out like CleanRL's: one function of a batch.

- dqn:         y = r + gamma * (1 - terminated) * max_a' Q_target(s', a')
- double_dqn:  y = r + gamma * (1 - terminated) * Q_target(s', argmax_a' Q_online(s', a'))
- dueling_dqn: the double_dqn target on a dueling network (as in Wang et al. 2016).

With several action dimensions (a branching head) the bootstrap term is the mean over branches
of each branch's value (Tavakoli et al. 2018), and every branch regresses onto the same y.
Truncated transitions bootstrap: only `terminated` stops the return.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn
from torch.nn import functional

from service.config import RunConfig
from service.learner.actions import ActionCodec
from service.learner.networks import QNetwork
from service.replay import Batch


class Learner:
    def __init__(self, config: RunConfig, obs_dim: int, codec: ActionCodec,
                 generator: torch.Generator) -> None:
        self.config = config
        self.codec = codec
        self.double = config.algo != "dqn"
        dueling = config.algo == "dueling_dqn"
        self.online = QNetwork(obs_dim, codec.dims, codec.bins, config.hidden_sizes, dueling,
                               generator)
        self.target = QNetwork(obs_dim, codec.dims, codec.bins, config.hidden_sizes, dueling,
                               generator)
        self.target.load_state_dict(self.online.state_dict())
        self.target.requires_grad_(False)
        # fused: one kernel per step instead of a loop over parameters (a quarter faster here)
        self.optimizer = torch.optim.Adam(self.online.parameters(), lr=config.lr, fused=True)
        self.greedy = self.online.numpy_greedy()
        self._loss = functional.smooth_l1_loss if config.loss == "huber" else functional.mse_loss
        self.updates = 0

    def epsilon(self, step: int) -> float:
        c = self.config
        frac = min(1.0, step / c.epsilon_decay_frames)
        return c.epsilon_start + frac * (c.epsilon_end - c.epsilon_start)

    def act(self, obs: np.ndarray, epsilon: float, rng: np.random.Generator) -> np.ndarray:
        """epsilon-greedy: one random draw decides, a second picks the random action."""
        if rng.random() < epsilon:
            return rng.integers(0, self.codec.bins, size=self.codec.dims, dtype=np.int64)
        return self.greedy(obs)

    def update(self, batch: Batch) -> float:
        obs = torch.from_numpy(batch.obs)
        next_obs = torch.from_numpy(batch.next_obs)
        action = torch.from_numpy(batch.action).unsqueeze(-1)
        reward = torch.from_numpy(batch.reward)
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
        loss = self._loss(q, y.unsqueeze(1).expand_as(q))
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.config.max_grad_norm is not None:
            nn.utils.clip_grad_norm_(self.online.parameters(), self.config.max_grad_norm)
        self.optimizer.step()
        self.updates += 1
        return float(loss.detach())

    def sync_target(self) -> None:
        self.target.load_state_dict(self.online.state_dict())

    # --- state for checkpoints: plain tensors only, so safetensors can hold them -------------

    def policy_tensors(self) -> dict[str, torch.Tensor]:
        return {k: v.detach().clone() for k, v in self.online.state_dict().items()}

    def load_policy(self, tensors: dict[str, torch.Tensor]) -> None:
        self.online.load_state_dict(tensors)

    def tensors(self) -> dict[str, torch.Tensor]:
        out = {f"online.{k}": v.detach().clone() for k, v in self.online.state_dict().items()}
        out |= {f"target.{k}": v.detach().clone() for k, v in self.target.state_dict().items()}
        for i, state in self.optimizer.state_dict()["state"].items():
            for name, value in state.items():
                out[f"optim.{i}.{name}"] = torch.as_tensor(value).detach().clone()
        return out

    def load_tensors(self, tensors: dict[str, torch.Tensor], updates: int) -> None:
        def part(prefix: str) -> dict[str, torch.Tensor]:
            return {k[len(prefix):]: v for k, v in tensors.items() if k.startswith(prefix)}

        self.online.load_state_dict(part("online."))
        self.target.load_state_dict(part("target."))
        state: dict[int, dict[str, torch.Tensor]] = {}
        for key, value in part("optim.").items():
            i, name = key.split(".", 1)
            state.setdefault(int(i), {})[name] = value.clone()
        groups = self.optimizer.state_dict()["param_groups"]
        self.optimizer.load_state_dict({"state": state, "param_groups": groups})
        self.updates = updates

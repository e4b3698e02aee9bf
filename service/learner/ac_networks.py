"""Actor-critic networks for Box actions (SAC, TD3), initialised from an explicit generator
with nn.Linear's default distributions (as SB3's off-policy MLPs are).

The twin critics are one `CriticEnsemble`: both members' layers are stored stacked
([2, in, out], one tensor per layer for checkpoints and Polyak updates) and evaluated member by
member with `addmm` on views of them: on one CPU core a batched `baddbmm` was ~25% slower for
the 256x256 layers and ~10x slower for the one-wide output layer (bench in the commit that
made this change). Acting
runs in numpy on views of the actor's parameters (updated in place by Adam and by
load_state_dict), which costs far less than a torch call for one observation.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import numpy as np
import torch
from torch import nn
from torch.nn import functional

from service.learner.networks import _mlp

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0  # SB3's clamp of the Gaussian actor's log std


class CriticEnsemble(nn.Module):
    """`n` Q(s, a) MLPs on concat(obs, action): forward gives Q[n, batch]."""

    def __init__(self, n: int, obs_dim: int, act_dim: int, hidden: tuple[int, ...],
                 generator: torch.Generator) -> None:
        super().__init__()
        self.n = n
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for a, b in itertools.pairwise([obs_dim + act_dim, *hidden, 1]):
            w, bias = torch.empty(n, a, b), torch.empty(n, 1, b)
            bound = 1.0 / math.sqrt(a)
            for k in range(n):  # member k like nn.Linear(a, b), stored transposed
                wk = torch.empty(b, a)
                nn.init.kaiming_uniform_(wk, a=math.sqrt(5), generator=generator)
                w[k] = wk.t()
                bias[k, 0].uniform_(-bound, bound, generator=generator)
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(bias))

    def forward(self, obs: torch.Tensor, action: torch.Tensor,
                members: int | None = None) -> torch.Tensor:
        """Q[n, batch]; `members=k`: only the first k members."""
        k = self.n if members is None else members
        x = torch.cat([obs, action], dim=-1)
        # unbind: one view per member, whose gradients come back as one stacked tensor
        layers = [(w.unbind(0), b.unbind(0)) for w, b in zip(self.weights, self.biases,
                                                               strict=True)]
        last = len(layers) - 1
        out = []
        for member in range(k):
            z = x
            for i, (ws, bs) in enumerate(layers):
                z = torch.addmm(bs[member], z, ws[member])
                if i < last:
                    z = torch.relu(z)
            out.append(z)
        return torch.cat(out, dim=-1).t()


class GaussianActor(nn.Module):
    """SAC's actor: an MLP, then the mean and log std of a Gaussian squashed by tanh."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...],
                 generator: torch.Generator) -> None:
        super().__init__()
        self.torso = _mlp([obs_dim, *hidden], generator)
        self.heads = _mlp([hidden[-1], 2 * act_dim], generator)  # [mean | log std]
        self.act_dim = act_dim

    def _stats(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        z = obs
        for lin in self.torso:
            z = torch.relu(functional.linear(z, lin.weight, lin.bias))
        out = functional.linear(z, self.heads[0].weight, self.heads[0].bias)
        mean, log_std = out.split(self.act_dim, dim=-1)
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)

    def sample(self, obs: torch.Tensor, generator: torch.Generator
               ) -> tuple[torch.Tensor, torch.Tensor]:
        """(tanh(u), log pi(tanh(u))) with u ~ N(mean, std), reparameterised."""
        mean, log_std = self._stats(obs)
        std = log_std.exp()
        noise = torch.randn(mean.shape, generator=generator)
        u = mean + std * noise
        action = torch.tanh(u)
        # Gaussian log density of u, then the tanh change of variables (SB3's 1e-6)
        log_prob = (-0.5 * noise.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        log_prob = log_prob - torch.log(1.0 - action.pow(2) + 1e-6).sum(-1)
        return action, log_prob

    def numpy_policy(self) -> Callable[[np.ndarray, np.random.Generator | None], np.ndarray]:
        """tanh(mean + std * N(0, 1)) for one observation (rng None: tanh(mean))."""
        torso = [(lin.weight.detach().numpy(), lin.bias.detach().numpy()) for lin in self.torso]
        hw, hb = self.heads[0].weight.detach().numpy(), self.heads[0].bias.detach().numpy()
        n = self.act_dim

        def policy(obs: np.ndarray, rng: np.random.Generator | None) -> np.ndarray:
            z = obs
            for w, b in torso:
                z = np.maximum(w @ z + b, 0.0)
            out = hw @ z + hb
            mean = out[:n]
            if rng is None:
                return np.tanh(mean).astype(np.float32)
            std = np.exp(np.clip(out[n:], LOG_STD_MIN, LOG_STD_MAX))
            return np.tanh(mean + std * rng.standard_normal(n)).astype(np.float32)

        return policy


class DeterministicActor(nn.Module):
    """TD3's actor: an MLP ending in tanh."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...],
                 generator: torch.Generator) -> None:
        super().__init__()
        self.layers = _mlp([obs_dim, *hidden, act_dim], generator)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        z = obs
        last = len(self.layers) - 1
        for i, lin in enumerate(self.layers):
            z = functional.linear(z, lin.weight, lin.bias)
            z = torch.tanh(z) if i == last else torch.relu(z)
        return z

    def numpy_policy(self) -> Callable[[np.ndarray], np.ndarray]:
        layers = [(lin.weight.detach().numpy(), lin.bias.detach().numpy())
                  for lin in self.layers]

        def policy(obs: np.ndarray) -> np.ndarray:
            z = obs
            for w, b in layers[:-1]:
                z = np.maximum(w @ z + b, 0.0)
            w, b = layers[-1]
            return np.tanh(w @ z + b)

        return policy

"""Q-networks: an MLP torso and a factorised head giving Q[batch, dims, bins].

Weights are initialised from an explicit torch.Generator (PyTorch's default init uses the
global RNG) with the same distributions as nn.Linear's defaults.
"""

from __future__ import annotations

import itertools
import math

import torch
from torch import nn


def _init_linear(layer: nn.Linear, generator: torch.Generator) -> None:
    nn.init.kaiming_uniform_(layer.weight, a=math.sqrt(5), generator=generator)
    bound = 1.0 / math.sqrt(layer.in_features)
    nn.init.uniform_(layer.bias, -bound, bound, generator=generator)


def _mlp(sizes: list[int], generator: torch.Generator) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in itertools.pairwise(sizes):
        lin = nn.Linear(a, b)
        _init_linear(lin, generator)
        layers += [lin, nn.ReLU()]
    return nn.Sequential(*layers)


class QNetwork(nn.Module):
    """Q-values per action dimension. `dueling`: Q_d = V + A_d - mean(A_d) per branch, the
    Branching Dueling Q-Network's aggregation (Tavakoli et al. 2018); one branch for Discrete."""

    def __init__(self, obs_dim: int, dims: int, bins: int, hidden: tuple[int, ...],
                 dueling: bool, generator: torch.Generator) -> None:
        super().__init__()
        self.dims, self.bins, self.dueling = dims, bins, dueling
        self.torso = _mlp([obs_dim, *hidden], generator)
        self.advantage = nn.Linear(hidden[-1], dims * bins)
        _init_linear(self.advantage, generator)
        self.value = nn.Linear(hidden[-1], 1) if dueling else None
        if self.value is not None:
            _init_linear(self.value, generator)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        z = self.torso(obs)
        adv = self.advantage(z).view(-1, self.dims, self.bins)
        if self.value is None:
            return adv
        return self.value(z).unsqueeze(-1) + adv - adv.mean(dim=-1, keepdim=True)

"""Q-networks: an MLP torso and a factorised head giving Q[batch, dims, bins].

Weights are initialised from an explicit torch.Generator (PyTorch's default init uses the
global RNG) with the same distributions as nn.Linear's defaults.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import numpy as np
import torch
from torch import nn
from torch.nn import functional


def _init_linear(layer: nn.Linear, generator: torch.Generator) -> None:
    nn.init.kaiming_uniform_(layer.weight, a=math.sqrt(5), generator=generator)
    bound = 1.0 / math.sqrt(layer.in_features)
    nn.init.uniform_(layer.bias, -bound, bound, generator=generator)


def _mlp(sizes: list[int], generator: torch.Generator) -> nn.ModuleList:
    layers = nn.ModuleList()
    for a, b in itertools.pairwise(sizes):
        lin = nn.Linear(a, b)
        _init_linear(lin, generator)
        layers.append(lin)
    return layers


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
        # functional calls: module-call overhead is a large share of such small layers
        z = obs
        for lin in self.torso:
            z = torch.relu(functional.linear(z, lin.weight, lin.bias))
        adv = functional.linear(z, self.advantage.weight, self.advantage.bias)
        adv = adv.view(-1, self.dims, self.bins)
        if self.value is None:
            return adv
        value = functional.linear(z, self.value.weight, self.value.bias)
        return value.unsqueeze(-1) + adv - adv.mean(dim=-1, keepdim=True)

    def numpy_greedy(self) -> Callable[[np.ndarray], np.ndarray]:
        """argmax_a Q(obs, a) per dimension for one observation, in numpy on views of the
        parameters (they are updated in place, so the views stay current). The dueling value
        and mean advantage are the same for every bin, so the advantages decide alone."""
        torso = [(lin.weight.detach().numpy(), lin.bias.detach().numpy()) for lin in self.torso]
        head_w = self.advantage.weight.detach().numpy()
        head_b = self.advantage.bias.detach().numpy()
        dims, bins = self.dims, self.bins

        def greedy(obs: np.ndarray) -> np.ndarray:
            z = obs
            for w, b in torso:
                z = np.maximum(w @ z + b, 0.0)
            return (head_w @ z + head_b).reshape(dims, bins).argmax(axis=-1)

        return greedy

"""Q-networks: an MLP torso and a factorised head giving Q[batch, dims, bins].

Weights are initialised from an explicit torch.Generator (PyTorch's default init uses the
global RNG) with the same distributions as nn.Linear's defaults. `noisy`: every layer is a
factorised Gaussian NoisyLinear (Fortunato et al. 2018); its noise is a buffer, so it is part
of the checkpoint and the digest like the weights.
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


class NoisyLinear(nn.Module):
    """y = (mu_w + sigma_w * (f(e_out) f(e_in)^T)) x + mu_b + sigma_b * f(e_out), f(x) =
    sign(x) sqrt(|x|), e ~ N(0, 1) drawn by `reset_noise` from the given generator."""

    def __init__(self, n_in: int, n_out: int, sigma0: float,
                 generator: torch.Generator) -> None:
        super().__init__()
        self.in_features, self.out_features = n_in, n_out
        bound = 1.0 / math.sqrt(n_in)
        self.weight_mu = nn.Parameter(torch.empty(n_out, n_in).uniform_(-bound, bound,
                                                                         generator=generator))
        self.bias_mu = nn.Parameter(torch.empty(n_out).uniform_(-bound, bound,
                                                                generator=generator))
        self.weight_sigma = nn.Parameter(torch.full((n_out, n_in), sigma0 * bound))
        self.bias_sigma = nn.Parameter(torch.full((n_out,), sigma0 * bound))
        self.register_buffer("eps_in", torch.zeros(n_in))
        self.register_buffer("eps_out", torch.zeros(n_out))
        self.reset_noise(generator)

    def reset_noise(self, generator: torch.Generator) -> None:
        def f(n: int) -> torch.Tensor:
            x = torch.randn(n, generator=generator)
            return x.sign() * x.abs().sqrt()

        # in place: numpy views of these buffers (numpy_greedy) stay current
        self.eps_in.copy_(f(self.in_features))
        self.eps_out.copy_(f(self.out_features))

    @property
    def weight(self) -> torch.Tensor:
        return self.weight_mu + self.weight_sigma * torch.outer(self.eps_out, self.eps_in)

    @property
    def bias(self) -> torch.Tensor:
        return self.bias_mu + self.bias_sigma * self.eps_out

    def numpy_weights(self) -> Callable[[], tuple[np.ndarray, np.ndarray]]:
        wm, ws = self.weight_mu.detach().numpy(), self.weight_sigma.detach().numpy()
        bm, bs = self.bias_mu.detach().numpy(), self.bias_sigma.detach().numpy()
        ei, eo = self.eps_in.numpy(), self.eps_out.numpy()
        return lambda: (wm + ws * np.outer(eo, ei), bm + bs * eo)


def _layer(n_in: int, n_out: int, noisy: float | None,
           generator: torch.Generator) -> nn.Module:
    if noisy is not None:
        return NoisyLinear(n_in, n_out, noisy, generator)
    lin = nn.Linear(n_in, n_out)
    _init_linear(lin, generator)
    return lin


def _numpy_weights(layer: nn.Module) -> Callable[[], tuple[np.ndarray, np.ndarray]]:
    if isinstance(layer, NoisyLinear):
        return layer.numpy_weights()
    w, b = layer.weight.detach().numpy(), layer.bias.detach().numpy()
    return lambda: (w, b)


class QNetwork(nn.Module):
    """Q-values per action dimension. `dueling`: Q_d = V + A_d - mean(A_d) per branch, the
    Branching Dueling Q-Network's aggregation (Tavakoli et al. 2018); one branch for Discrete."""

    def __init__(self, obs_dim: int, dims: int, bins: int, hidden: tuple[int, ...],
                 dueling: bool, generator: torch.Generator,
                 noisy_sigma0: float | None = None) -> None:
        """`noisy_sigma0`: NoisyLinear layers with that sigma0 (None: plain layers)."""
        super().__init__()
        self.dims, self.bins, self.dueling = dims, bins, dueling
        if noisy_sigma0 is None:
            self.torso = _mlp([obs_dim, *hidden], generator)
        else:
            self.torso = nn.ModuleList(_layer(a, b, noisy_sigma0, generator)
                                       for a, b in itertools.pairwise([obs_dim, *hidden]))
        self.advantage = _layer(hidden[-1], dims * bins, noisy_sigma0, generator)
        self.value = _layer(hidden[-1], 1, noisy_sigma0, generator) if dueling else None

    def reset_noise(self, generator: torch.Generator) -> None:
        for m in self.modules():
            if isinstance(m, NoisyLinear):
                m.reset_noise(generator)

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
        torso = [_numpy_weights(lin) for lin in self.torso]
        head = _numpy_weights(self.advantage)
        dims, bins = self.dims, self.bins

        def greedy(obs: np.ndarray) -> np.ndarray:
            z = obs
            for layer in torso:
                w, b = layer()
                z = np.maximum(w @ z + b, 0.0)
            head_w, head_b = head()
            return (head_w @ z + head_b).reshape(dims, bins).argmax(axis=-1)

        return greedy

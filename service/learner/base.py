"""What the run, the checkpoint, the digest, the restore engine and the daemon know of a
learner, whatever its algorithm.

- `act(obs, step, rng, explore)`: the action to store in the replay memory (int indices per
  dimension for the DQN family, a float vector in [-1, 1] for SAC/TD3); `explore=False` is the
  greedy/deterministic policy (evaluation). `step` is the count of actions taken so far
  (epsilon schedules, random warm-up); every random draw comes from `rng`.
- `to_env(action)`: the env action for a stored one.
- `update(batch)`: one gradient step; returns the loss and, for prioritized replay, each
  sample's |TD error|. `update_impl()` says which implementation runs it (SAC's and TD3's
  native one or the Python reference; service/learner/native).
- `tensors()` / `load_tensors()`: what a checkpoint holds (every network, Adam's moments and
  step counts, learned scalars such as SAC's log entropy coefficient), named `online.*`,
  `target.*` and `optim.*` so that service/checkpoint.py finds them by prefix.
- `policy_tensors()` / `load_policy()`: the paper's weight snapshot W_j (design/restore.md:
  "the model's weights"). For the DQN family the online network (the target follows it at
  the next sync); for an actor-critic every network: actor, both critics and their targets,
  and the entropy coefficient, because a restored actor with critics from a later time would
  be trained against values it never produced. Optimizer moments are not part of W_j.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np
import torch
from numpy.typing import NDArray

from service.replay import Batch


class UpdateResult(NamedTuple):
    loss: float
    td_abs: NDArray[np.float32] | None  # per sample, for the priorities (None: not needed)


class UpdateImpl(NamedTuple):
    name: str  # "native", "python", or "pending" (SAC/TD3 before their first update)
    reason: str  # why the Python update runs where the native one was wanted ("" otherwise)


class Learner(Protocol):
    updates: int
    action_dims: int
    action_dtype: type[np.generic]

    def epsilon(self, step: int) -> float:
        """The exploration rate reported for `step` (0 where the policy itself explores)."""
        ...

    def act(self, obs: np.ndarray, step: int, rng: np.random.Generator,
            explore: bool = True) -> np.ndarray: ...

    def to_env(self, action: np.ndarray) -> int | NDArray[np.floating]: ...

    def update(self, batch: Batch) -> UpdateResult: ...

    def update_impl(self) -> UpdateImpl: ...

    def sync_target(self) -> None:
        """The DQN family's hard target copy (every `target_update_every` frames); learners
        with soft target updates do theirs inside `update`."""
        ...

    def tensors(self) -> dict[str, torch.Tensor]: ...

    def load_tensors(self, tensors: dict[str, torch.Tensor], updates: int) -> None: ...

    def policy_tensors(self) -> dict[str, torch.Tensor]: ...

    def load_policy(self, tensors: dict[str, torch.Tensor]) -> None: ...


def scaled_reward(batch: Batch, scale: float) -> torch.Tensor:
    """The batch's rewards times the run's reward_scale (untouched at 1, bit for bit)."""
    reward = torch.from_numpy(batch.reward)
    return reward if scale == 1.0 else reward * scale


def module_tensors(prefix: str, module: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {f"{prefix}{k}": v.detach().clone() for k, v in module.state_dict().items()}


def part(tensors: dict[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
    return {k[len(prefix):]: v for k, v in tensors.items() if k.startswith(prefix)}


def optim_tensors(prefix: str, optimizer: torch.optim.Optimizer) -> dict[str, torch.Tensor]:
    """Adam's per-parameter state as plain tensors: `{prefix}{param index}.{name}`."""
    out = {}
    for i, state in optimizer.state_dict()["state"].items():
        for name, value in state.items():
            out[f"{prefix}{i}.{name}"] = torch.as_tensor(value).detach().clone()
    return out


def load_optim(optimizer: torch.optim.Optimizer, tensors: dict[str, torch.Tensor]) -> None:
    """The inverse of optim_tensors, given the tensors with its prefix removed."""
    state: dict[int, dict[str, torch.Tensor]] = {}
    for key, value in tensors.items():
        i, name = key.split(".", 1)
        state.setdefault(int(i), {})[name] = value.clone()
    groups = optimizer.state_dict()["param_groups"]
    optimizer.load_state_dict({"state": state, "param_groups": groups})

"""Helpers shared by the service tests (imported by module name: pytest puts this directory
on sys.path)."""

from __future__ import annotations

from typing import Any

from service import RunConfig


def small_config(**overrides: Any) -> RunConfig:
    base: dict[str, Any] = dict(
        env_id="CartPole-v1", seed=3, hidden_sizes=(16,), batch_size=16, replay_capacity=400,
        block_size=100, learning_starts=50, train_every=4, target_update_every=100,
        epsilon_decay_frames=500)
    base.update(overrides)
    return RunConfig(**base)

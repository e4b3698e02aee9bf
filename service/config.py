"""RunConfig: everything that defines a training run, validated once and passed down."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

Algo = Literal["dqn", "double_dqn", "dueling_dqn"]
Loss = Literal["huber", "mse"]
OnViolation = Literal["rollback", "quarantine", "alert"]
RestoreMode = Literal["exact", "paper"]


class RunConfig(BaseModel):
    """Hyperparameters and policies of one run. Frozen: a run's config never changes.

    `env_kwargs` go to gymnasium.make (e.g. a MuJoCo env's `xml_file`). `guard=None` means:
    on for MuJoCo envs, off otherwise. `replay_capacity` must be a multiple
    of `block_size` (blocks then map onto whole ring-buffer slot ranges) and hold at least two
    blocks (the paper's case 3 refills two blocks).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    env_id: str = Field(min_length=1)
    env_kwargs: dict[str, str | int | float | bool] = Field(default_factory=dict)
    seed: int = Field(default=0, ge=0, lt=2**63)
    algo: Algo = "double_dqn"
    loss: Loss = "huber"
    gamma: float = Field(default=0.99, ge=0.0, le=1.0)
    lr: float = Field(default=1e-3, gt=0.0, lt=1.0)
    batch_size: int = Field(default=64, ge=1)
    hidden_sizes: tuple[int, ...] = (128, 128)
    replay_capacity: int = Field(default=50_000, ge=2)
    block_size: int = Field(default=1_000, ge=1)
    learning_starts: int = Field(default=1_000, ge=0)
    train_every: int = Field(default=1, ge=1)
    gradient_steps: int = Field(default=1, ge=1)
    target_update_every: int = Field(default=500, ge=1)
    epsilon_start: float = Field(default=1.0, ge=0.0, le=1.0)
    epsilon_end: float = Field(default=0.05, ge=0.0, le=1.0)
    epsilon_decay_frames: int = Field(default=10_000, ge=1)
    max_grad_norm: float | None = Field(default=10.0, gt=0.0)
    action_bins: int = Field(default=5, ge=2, le=255)
    guard: bool | None = None
    on_violation: OnViolation = "rollback"
    restore_mode: RestoreMode = "exact"
    restore_new_episode: bool = True
    # rollback and quarantine: in place of the violating step, store its (obs, action) as the
    # end of the episode without reward, so the learner sees the glitch as a dead end instead
    # of never seeing it (see README, headline experiment).
    glitch_terminal: bool = True
    retention_bytes: int = Field(default=1 << 30, ge=1 << 16)

    @field_validator("hidden_sizes")
    @classmethod
    def _positive_layers(cls, sizes: tuple[int, ...]) -> tuple[int, ...]:
        if not sizes or any(s < 1 for s in sizes):
            raise ValueError(f"hidden_sizes must be non-empty positive sizes, got {sizes}")
        return sizes

    @model_validator(mode="after")
    def _consistent(self) -> RunConfig:
        if self.replay_capacity % self.block_size:
            raise ValueError(
                f"replay_capacity={self.replay_capacity} must be a multiple of "
                f"block_size={self.block_size}")
        if self.replay_capacity < 2 * self.block_size:
            raise ValueError(
                f"replay_capacity={self.replay_capacity} must hold at least two blocks "
                f"(block_size={self.block_size})")
        if self.epsilon_end > self.epsilon_start:
            raise ValueError(
                f"epsilon_end={self.epsilon_end} must not exceed "
                f"epsilon_start={self.epsilon_start}")
        return self

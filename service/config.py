"""RunConfig: everything that defines a training run, validated once and passed down."""

from __future__ import annotations

import os
from dataclasses import asdict
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from detectors import Profile
from service.errors import InvalidValue
from service.guard_profile import (
    MAX_CALIBRATE_STEPS,
    check_calibrate_steps,
    detector_selection,
    profile_fields,
)

Algo = Literal["dqn", "double_dqn", "dueling_dqn", "sac", "td3"]
DQN_FAMILY = ("dqn", "double_dqn", "dueling_dqn")
ACTOR_CRITIC = ("sac", "td3")
Loss = Literal["huber", "mse"]
OnViolation = Literal["rollback", "quarantine", "alert"]
RestoreMode = Literal["exact", "paper"]
Detection = Literal["inline", "deferred"]
LateRollback = Literal["exact", "weights"]
TrainOn = Literal["all", "checked"]


class RunConfig(BaseModel):
    """Hyperparameters and policies of one run. Frozen: a run's config never changes.

    `env_kwargs` go to gymnasium.make (e.g. a MuJoCo env's `xml_file`). `guard=None` means:
    on for MuJoCo envs, off otherwise. `replay_capacity` must be a multiple
    of `block_size` (blocks then map onto whole ring-buffer slot ranges) and hold at least two
    blocks (the paper's case 3 refills two blocks).

    The guard's choice: `guard_profile` is a `detectors.Profile` as a dict of its fields (or a
    Profile), or a path to a profile JSON file; `guard_detectors` a subset of
    `detectors.DETECTOR_ORDER` (None: all); `calibrate_steps` > 0 calibrates the guard on the
    run's env before training. `Run.create` resolves them once (reads the file, calibrates)
    and stores the config with the profile in use inline, so a reopened run uses exactly the
    same thresholds.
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
    # every learner: its update regresses onto reward_scale * r (the replay memory, the
    # records and the reported returns keep the env's reward). Large per-step rewards (e.g.
    # HumanoidStandup's ~30 a step, Q ~ 3,000 at gamma 0.99) leave a Huber loss in its linear
    # part, where it learns the values at lr per step.
    reward_scale: float = Field(default=1.0, gt=0.0, lt=1e6)
    action_bins: int = Field(default=5, ge=2, le=255)
    # the DQN family: factorised Gaussian noisy layers (Fortunato et al. 2018) in the Q-network
    noisy: bool = False
    noisy_sigma0: float = Field(default=0.5, gt=0.0)
    # every learner: prioritized experience replay (Schaul et al. 2016; service/priorities.py)
    prioritized: bool = False
    per_alpha: float = Field(default=0.6, ge=0.0, le=1.0)
    per_beta: float = Field(default=0.4, ge=0.0, le=1.0)  # annealed to 1 over per_beta_frames
    per_beta_frames: int = Field(default=100_000, ge=1)
    per_eps: float = Field(default=1e-6, gt=0.0)
    # SAC and TD3 (Box actions): soft target updates; SAC's entropy coefficient (None: tuned
    # automatically towards -dims, starting at 1 as in SB3), TD3's noises and policy delay
    tau: float = Field(default=0.005, gt=0.0, le=1.0)
    ent_coef: float | None = Field(default=None, gt=0.0)
    action_noise: float = Field(default=0.1, ge=0.0)
    target_noise: float = Field(default=0.2, ge=0.0)
    noise_clip: float = Field(default=0.5, ge=0.0)
    policy_delay: int = Field(default=2, ge=1)
    guard: bool | None = None
    guard_profile: dict[str, Any] | str | None = None
    guard_detectors: tuple[str, ...] | None = None
    calibrate_steps: int = Field(default=0, ge=0, le=MAX_CALIBRATE_STEPS)
    on_violation: OnViolation = "rollback"
    restore_mode: RestoreMode = "exact"
    restore_new_episode: bool = True
    # rollback and quarantine: in place of the violating step, store its (obs, action) as the
    # end of the episode without reward, so the learner sees the glitch as a dead end instead
    # of never seeing it (see README, headline experiment).
    glitch_terminal: bool = True
    # "deferred": the detectors run in their own process, `detection_lag` frames behind the
    # step loop (one hand-off per that many frames; at most two hand-offs outstanding); a
    # violation found late restores the newest checkpoint at or before its frame
    # (service/detection/process.py, README "Late detection").
    detection: Detection = "inline"
    detection_lag: int = Field(default=500, ge=1, le=100_000)
    # What a rollback does with a late finding (deferred detection): "exact" restores the whole
    # learning state to the newest checkpoint at or before the glitch (the experience since is
    # gone too); "weights" puts back only what the learner learned (networks, target,
    # optimizer, update count) from that checkpoint and keeps the experience since, the
    # glitched transitions rewritten as dead ends (copies quarantined), as an audit's repair.
    late_rollback: LateRollback = "exact"
    # Deferred detection: "checked" trains the learner only on transitions the detector has
    # already cleared (learning waits for the verdicts, about one to three lags), so a late
    # finding has nothing learned to undo: on_violation="rollback" rewrites the glitched
    # transition in place as a dead end (a copy quarantined) and ends its episode if it still
    # runs; no restore, the frames do not move. "all": train on everything stored.
    train_on: TrainOn = "all"
    retention_bytes: int = Field(default=1 << 30, ge=1 << 16)
    # Violation capsules (the physics of the 30 steps before a violating step and 10 after,
    # service/storage/capsules.py): the newest this many are kept, within a quarter of
    # retention_bytes; 0: none are stored and the guard keeps no ring.
    capsule_max: int = Field(default=100, ge=0, le=1_000_000)

    @field_validator("hidden_sizes")
    @classmethod
    def _positive_layers(cls, sizes: tuple[int, ...]) -> tuple[int, ...]:
        if not sizes or any(s < 1 for s in sizes):
            raise ValueError(f"hidden_sizes must be non-empty positive sizes, got {sizes}")
        return sizes

    @field_validator("guard_profile", mode="before")
    @classmethod
    def _profile_input(cls, value: Any) -> Any:
        if isinstance(value, Profile):
            return asdict(value)
        if isinstance(value, os.PathLike):
            return os.fspath(value)
        return value

    @field_validator("guard_profile")
    @classmethod
    def _profile_fields(cls, value: dict[str, Any] | str | None) -> dict[str, Any] | str | None:
        if isinstance(value, dict):
            return profile_fields(value)
        if isinstance(value, str) and not value.strip():
            raise InvalidValue("guard_profile", value, "a path must not be empty")
        return value

    @field_validator("guard_detectors")
    @classmethod
    def _detectors(cls, names: tuple[str, ...] | None) -> tuple[str, ...] | None:
        return None if names is None else detector_selection(names)

    @field_validator("calibrate_steps")
    @classmethod
    def _calibrate_steps(cls, steps: int) -> int:
        return check_calibrate_steps(steps)

    @model_validator(mode="after")
    def _guard_choice(self) -> RunConfig:
        if self.guard is False:
            for name in ("guard_profile", "guard_detectors"):
                if getattr(self, name) is not None:
                    raise InvalidValue(name, getattr(self, name),
                                       "chooses the guard, but guard=False turns it off")
            if self.calibrate_steps:
                raise InvalidValue("calibrate_steps", self.calibrate_steps,
                                   "calibrates the guard, but guard=False turns it off")
            if self.detection == "deferred":
                raise InvalidValue("detection", self.detection,
                                   "defers the guard's detectors, but guard=False turns it off")
        if self.train_on == "checked" and self.detection != "deferred":
            raise InvalidValue("train_on", self.train_on,
                               "waits for the deferred detector's verdicts: it needs "
                               "detection='deferred'")
        if self.train_on == "checked" and self.prioritized:
            raise InvalidValue("train_on", self.train_on,
                               "samples the checked part of the replay memory uniformly: it "
                               "does not combine with prioritized=True")
        if self.detection == "deferred" and not self.restore_new_episode:
            raise InvalidValue("restore_new_episode", self.restore_new_episode,
                               "deferred detection restores to a checkpoint whose episode the "
                               "detector process has already moved past: it needs True")
        if self.calibrate_steps and self.guard_profile is not None:
            raise InvalidValue("calibrate_steps", self.calibrate_steps,
                               "calibration starts from the model's defaults, not from a given "
                               "guard_profile: give one or the other")
        return self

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
        if self.noisy and self.algo not in DQN_FAMILY:
            raise InvalidValue("noisy", self.noisy,
                               f"noisy layers are a DQN-family option, algo={self.algo!r}")
        if self.epsilon_end > self.epsilon_start:
            raise ValueError(
                f"epsilon_end={self.epsilon_end} must not exceed "
                f"epsilon_start={self.epsilon_start}")
        return self

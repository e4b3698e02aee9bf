"""Run configurations known to train well, shared by the daemon's default run and bench/."""

from __future__ import annotations

from typing import Any

from scenes import GATEPUSH_ID, THINWALL_ID
from service.config import RunConfig


def thinwall_settings(seed: int = 0, frames: int = 60_000) -> dict[str, Any]:
    """DQN on ThinWall-v0: learns the glitch within ~25k frames when nothing stops it.

    gamma 0.95 makes the 14-step route through the wall clearly better paid than the 30-step
    route around it (the scene pays only +1 at the goal). Half the training episodes start
    anywhere in the arena (exploring starts): from the usual start, epsilon-greedy alone
    rarely finds the route around within 60k frames, so a guarded learner had nothing better
    to learn than "don't ram".
    """
    return {
        "env_id": THINWALL_ID, "env_kwargs": {"random_start_fraction": 0.5}, "seed": seed,
        "algo": "double_dqn", "gamma": 0.95, "lr": 5e-4, "glitch_terminal": True,
        "batch_size": 64, "hidden_sizes": (64, 64), "replay_capacity": 20_000,
        "block_size": 500, "learning_starts": 1_000, "train_every": 1,
        "target_update_every": 500, "epsilon_start": 1.0, "epsilon_end": 0.05,
        "epsilon_decay_frames": max(frames // 2, 1),
    }


def gatepush_settings(seed: int = 0, frames: int = 60_000) -> dict[str, Any]:
    """DQN on GatePush-v0, the second glitch-pays scene: ThinWall-v0's learner settings, so
    that the experiment compares the scenes, not the learners.

    Each of the two force axes is cut into `action_bins` 5 levels (-1, -0.5, 0, 0.5, 1), so
    full-force ramming and braking are both among the actions. gamma 0.95 makes the 12-step
    ram through the wall (60-75% of them pass) better paid than the ~37-step route through
    the gate; half the training episodes start anywhere in the arena (exploring starts), for
    the same reason as ThinWall-v0's.
    """
    return {**thinwall_settings(seed, frames), "env_id": GATEPUSH_ID, "action_bins": 5}


def sac_settings(env_id: str, seed: int = 0) -> dict[str, Any]:
    """SAC for a Box action space, rl-zoo's MuJoCo defaults (hyperparams/sac.yml: SB3's SAC
    with learning_starts 10k): [256, 256], lr 3e-4, batch 256, tau 0.005, gamma 0.99, the
    entropy coefficient tuned automatically; the replay memory holds 200k transitions instead
    of 1M so that a daemon holds several runs."""
    return {"env_id": env_id, "seed": seed, "algo": "sac", "hidden_sizes": (256, 256),
            "lr": 3e-4, "batch_size": 256, "tau": 0.005, "gamma": 0.99,
            "learning_starts": 10_000, "replay_capacity": 200_000, "block_size": 1_000,
            "train_every": 1, "gradient_steps": 1}


def _has_box_actions(env_id: str) -> bool:
    import gymnasium as gym

    env = gym.make(env_id)
    try:
        return isinstance(env.action_space, gym.spaces.Box)
    finally:
        env.close()


def preset_config(env_id: str, seed: int = 0, frames: int = 60_000,
                  **overrides: Any) -> RunConfig:
    """The preset for env_id: ThinWall-v0's or GatePush-v0's own; SAC for any other env with
    Box actions; else a small DQN network that trains visibly on two cores."""
    if env_id == THINWALL_ID:
        settings = thinwall_settings(seed, frames)
    elif env_id == GATEPUSH_ID:
        settings = gatepush_settings(seed, frames)
    elif _has_box_actions(env_id):
        settings = sac_settings(env_id, seed)
    else:
        settings = {"env_id": env_id, "seed": seed, "hidden_sizes": (64, 64),
                    "replay_capacity": 50_000, "block_size": 1_000, "learning_starts": 1_000,
                    "epsilon_decay_frames": 20_000}
    return RunConfig(**{**settings, **overrides})

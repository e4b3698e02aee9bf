"""Building a run's env (with the physics guard where it applies) and reading its physics state.

The guard wraps the env outside gymnasium's TimeLimit, so `info["violations"]` is set on every
step including the truncating one.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

import scenes
from detectors import PhysicsGuard
from service.config import RunConfig
from service.errors import InvalidValue

STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


def is_mujoco(env: gym.Env) -> bool:
    base = env.unwrapped
    return hasattr(base, "model") and hasattr(base, "data") and hasattr(base.model, "opt")


def make_env(config: RunConfig) -> tuple[gym.Env, PhysicsGuard | None]:
    scenes.register_envs()  # the project's own scenes; the registry is per process
    try:
        env = gym.make(config.env_id, **config.env_kwargs)
    except (gym.error.Error, TypeError) as exc:
        raise InvalidValue("env_id", config.env_id, str(exc)) from exc
    if not isinstance(env.observation_space, gym.spaces.Box):
        raise InvalidValue("env_id", config.env_id, "needs a Box observation space")
    mujoco_env = is_mujoco(env)
    guard_on = mujoco_env if config.guard is None else config.guard
    if guard_on and not mujoco_env:
        raise InvalidValue("guard", True, f"{config.env_id} is not a MuJoCo env")
    if not config.restore_new_episode and not mujoco_env:
        raise InvalidValue("restore_new_episode", False,
                           f"continuing an episode needs a MuJoCo env, {config.env_id} is not")
    if guard_on:
        guard = PhysicsGuard(env)
        return guard, guard
    return env, None


def physics_state(env: gym.Env) -> np.ndarray:
    """MuJoCo's integration state (mj_getState) or an empty array for other envs."""
    if not is_mujoco(env):
        return np.zeros(0)
    m, d = env.unwrapped.model, env.unwrapped.data
    state = np.empty(mujoco.mj_stateSize(m, STATE_SPEC))
    mujoco.mj_getState(m, d, state, STATE_SPEC)
    return state


def set_physics_state(env: gym.Env, state: np.ndarray, elapsed_steps: int) -> None:
    m, d = env.unwrapped.model, env.unwrapped.data
    mujoco.mj_setState(m, d, state, STATE_SPEC)
    mujoco.mj_forward(m, d)
    limit: Any = env
    while limit is not None and not isinstance(limit, gym.wrappers.TimeLimit):
        limit = getattr(limit, "env", None)
    if limit is not None:
        limit._elapsed_steps = elapsed_steps

"""What a run will hold in memory, estimated before it exists: the replay memory's arrays and
the networks (online, target and Adam's two moments), from the env's spaces."""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

import scenes
from service.config import RunConfig
from service.errors import InvalidValue

# gymnasium reads "module:Name" as "import module first": never from an API caller.
ENV_ID = re.compile(r"^[A-Za-z0-9_.\-/]{1,100}$")
# obs + next_obs (float32), reward (float32), action per dim (int64), frame, episode (int64),
# terminated, truncated, flagged (bool)
FIXED_BYTES = 4 + 8 + 8 + 3


@dataclass(frozen=True)
class Footprint:
    replay_bytes: int
    network_bytes: int
    batch_bytes: int  # one sampled batch and its activations, forward and backward

    @property
    def total(self) -> int:
        return self.replay_bytes + self.network_bytes + self.batch_bytes


def probe_env(config: RunConfig) -> tuple[int, int, int]:
    """(obs size, action dims, bins per dim) of the config's env, or InvalidValue naming the
    field at fault. Any failure of gymnasium to build the env is the caller's input."""
    if not ENV_ID.match(config.env_id):
        raise InvalidValue("env_id", config.env_id, "not a gymnasium env id")
    scenes.register_envs()  # the project's own scenes; the registry is per process
    try:
        env = gym.make(config.env_id, **config.env_kwargs)
    except Exception as exc:  # unknown id, missing package, bad kwargs: all the caller's input
        field = "env_kwargs" if config.env_kwargs and config.env_id in gym.registry else "env_id"
        raise InvalidValue(field, config.env_id if field == "env_id" else config.env_kwargs,
                           f"gymnasium cannot make it: {exc}") from exc
    try:
        obs, act = env.observation_space, env.action_space
    finally:
        env.close()
    if not isinstance(obs, gym.spaces.Box):
        raise InvalidValue("env_id", config.env_id, "needs a Box observation space")
    if isinstance(act, gym.spaces.Discrete):
        return int(np.prod(obs.shape)), 1, int(act.n)
    if isinstance(act, gym.spaces.Box):
        return int(np.prod(obs.shape)), int(np.prod(act.shape)), config.action_bins
    raise InvalidValue("env_id", config.env_id, f"unsupported action space {act}")


def footprint(config: RunConfig, obs_size: int, dims: int, bins: int) -> Footprint:
    per = 8 * obs_size + 8 * dims + FIXED_BYTES
    sizes = [obs_size, *config.hidden_sizes]
    params = sum((a + 1) * b for a, b in itertools.pairwise(sizes))
    params += (sizes[-1] + 1) * (dims * bins + 1)  # advantage head (+ dueling value head)
    widths = sum(config.hidden_sizes) + dims * bins
    batch = config.batch_size * (per + 3 * 4 * widths)
    return Footprint(config.replay_capacity * per, 16 * params, batch)


def check_budget(config: RunConfig, budget: int) -> Footprint:
    fp = footprint(config, *probe_env(config))
    if fp.network_bytes > budget:
        raise InvalidValue("hidden_sizes", list(config.hidden_sizes),
                           f"networks need {fp.network_bytes} bytes, over the memory budget of "
                           f"{budget} bytes")
    if fp.batch_bytes > budget:
        raise InvalidValue("batch_size", config.batch_size,
                           f"a batch needs {fp.batch_bytes} bytes, over the memory budget of "
                           f"{budget} bytes")
    if fp.total > budget:
        raise InvalidValue("replay_capacity", config.replay_capacity,
                           f"replay memory needs {fp.replay_bytes} bytes (+{fp.network_bytes} "
                           f"for networks), over the memory budget of {budget} bytes")
    return fp

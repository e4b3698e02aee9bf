"""Building a run's env (with the physics guard where it applies) and reading its physics state.

The guard wraps the env outside gymnasium's TimeLimit, so `info["violations"]` is set on every
step including the truncating one. `resolve_guard` decides, once when a run is created, which
guard the run has: on or off, and the profile it uses (given inline, read from a file,
calibrated on the run's env, shipped for the env id, or derived from the model).
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

import scenes
from detectors import DETECTOR_ORDER, GuardConfig, PhysicsGuard, Profile, shipped_profile
from detectors.calibrate import calibrate
from detectors.capsule import CAPSULE_AFTER, CAPSULE_BEFORE
from service.config import RunConfig
from service.errors import InvalidValue
from service.guard_profile import read_profile_file, with_source

STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


def is_mujoco(env: gym.Env) -> bool:
    base = env.unwrapped
    return hasattr(base, "model") and hasattr(base, "data") and hasattr(base.model, "opt")


# Calibration's generator: a child of the run's seed that Generators (service/state.py) never
# spawns, so calibrating draws nothing from the run's own random streams.
CALIBRATION_SPAWN_KEY = 1_000


def _raw_env(config: RunConfig) -> gym.Env:
    scenes.register_envs()  # the project's own scenes; the registry is per process
    try:
        env = gym.make(config.env_id, **config.env_kwargs)
    except (gym.error.Error, TypeError) as exc:
        raise InvalidValue("env_id", config.env_id, str(exc)) from exc
    if not isinstance(env.observation_space, gym.spaces.Box):
        env.close()
        raise InvalidValue("env_id", config.env_id, "needs a Box observation space")
    return env


def replay_env(config: RunConfig) -> gym.Env:
    """The run's env without a guard: what re-simulates its stored physics (a capsule)."""
    return _raw_env(config)


def _guard_on(config: RunConfig, mujoco_env: bool) -> bool:
    guard_on = mujoco_env if config.guard is None else config.guard
    if guard_on and not mujoco_env:
        raise InvalidValue("guard", True, f"{config.env_id} is not a MuJoCo env")
    if config.detection == "deferred" and not guard_on:
        raise InvalidValue("detection", config.detection,
                           f"defers the physics guard, which {config.env_id} does not have")
    if not guard_on:
        chosen = {"guard_profile": config.guard_profile,
                  "guard_detectors": config.guard_detectors,
                  "calibrate_steps": config.calibrate_steps or None}
        for name, value in chosen.items():
            if value is not None:
                raise InvalidValue(name, value, f"chooses the physics guard, which runs on "
                                                f"MuJoCo envs only; {config.env_id} is not one")
    return guard_on


def calibration_seed(seed: int) -> int:
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(CALIBRATION_SPAWN_KEY,)))
    return int(rng.integers(2**31))


def resolve_guard(config: RunConfig) -> RunConfig:
    """The config a run stores: `guard` decided, and when on, the profile in use inline (its
    `source`: inline, file, calibrated, shipped or default). A path is read and a calibration
    (on a separate env made like the run's) done here, once; `calibrate_steps` then is 0."""
    env = _raw_env(config)
    try:
        if not _guard_on(config, is_mujoco(env)):
            return _updated(config, guard=False)
        profile = _chosen_profile(config, env)
    finally:
        env.close()
    return _updated(config, guard=True, guard_profile=profile, calibrate_steps=0)


def _chosen_profile(config: RunConfig, env: gym.Env) -> dict[str, Any]:
    given = config.guard_profile
    if isinstance(given, dict):
        return with_source(given, "inline")
    if isinstance(given, str):
        return with_source(read_profile_file(given), "file")
    if config.calibrate_steps:
        try:
            found = calibrate(env, config.calibrate_steps, seed=calibration_seed(config.seed))
        except (ValueError, TypeError) as exc:
            raise InvalidValue("calibrate_steps", config.calibrate_steps,
                               f"calibration failed: {exc}") from exc
        return asdict(found)
    shipped = shipped_profile(config.env_id)
    if shipped is not None:
        return with_source(asdict(shipped), "shipped")
    return asdict(Profile(model=config.env_id))


def _updated(config: RunConfig, **changes: Any) -> RunConfig:
    return RunConfig.model_validate({**config.model_dump(), **changes})


def profile_in_use(config: RunConfig) -> Profile | None:
    """The guard's profile as a run stored it; None when the guard is off. A config stored
    before runs resolved their guard: the shipped profile if any."""
    if config.guard is False:
        return None
    given = config.guard_profile
    if isinstance(given, dict):
        return Profile(**given)
    if isinstance(given, str):  # never read here: the run would not be pinned to one content
        raise InvalidValue("guard_profile", given, "a path is read by Run.create only")
    shipped = shipped_profile(config.env_id)
    if shipped is not None:
        return Profile(**with_source(asdict(shipped), "shipped"))
    return Profile(model=config.env_id) if config.guard else None


# Deferred detection: records go to the detector process in batches of `detection_lag`, at
# most two batches in flight (service/detection/process.py), so a finding comes at most about
# three lags after its step; the capsule ring keeps that many more states (a finding later
# than this gets no capsule), within a bound on its memory.
MAX_CAPSULE_LAG = 3000


def make_env(config: RunConfig) -> tuple[gym.Env, PhysicsGuard | None]:
    env = _raw_env(config)
    mujoco_env = is_mujoco(env)
    guard_on = _guard_on(config, mujoco_env)
    if not config.restore_new_episode and not mujoco_env:
        raise InvalidValue("restore_new_episode", False,
                           f"continuing an episode needs a MuJoCo env, {config.env_id} is not")
    if guard_on:
        # no capsules stored: no ring either
        before, after = (CAPSULE_BEFORE, CAPSULE_AFTER) if config.capsule_max else (0, 0)
        inline = config.detection == "inline"
        guard = PhysicsGuard(env, GuardConfig(profile=profile_in_use(config),
                                              detectors=config.guard_detectors or DETECTOR_ORDER,
                                              inline=inline, capsule_before=before,
                                              capsule_after=after,
                                              capsule_lag=0 if inline else min(
                                                  3 * config.detection_lag, MAX_CAPSULE_LAG)))
        return guard, guard
    return env, None


def audit_env(config: RunConfig, profile: Profile | None,
              detectors: tuple[str, ...]) -> PhysicsGuard:
    """A run's env with the detectors an audit chooses (inline), whatever guard the run had:
    the guard reads the physics and never changes it, so the steps are the run's."""
    env = _raw_env(config)
    if not is_mujoco(env):
        env.close()
        raise InvalidValue("env_id", config.env_id, "an audit re-simulates MuJoCo envs only")
    # an audit stores no capsules: no ring
    return PhysicsGuard(env, GuardConfig(profile=profile, detectors=detectors, inline=True,
                                         capsule_before=0, capsule_after=0))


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

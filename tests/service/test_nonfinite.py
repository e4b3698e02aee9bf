"""A non-finite transition (an env that returns NaN) never enters the replay memory, is
recorded as a violation and kept in quarantine; training goes on."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from service import Run

NAN_EVERY = 37


class NanEnv(gym.Env[np.ndarray, int]):
    """A small real env: walk on a line; every NAN_EVERY-th step reports NaN."""

    observation_space = gym.spaces.Box(-10.0, 10.0, (2,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.x, self.t = float(self.np_random.uniform(-1, 1)), 0
        return np.array([self.x, 0.0], np.float32), {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.t += 1
        self.x += 0.1 if action else -0.1
        obs = np.array([self.x, self.t / 100], np.float32)
        if self.t % NAN_EVERY == 0:
            obs[0] = np.nan
        return obs, -abs(self.x), abs(self.x) > 5, self.t >= 200, {}


@pytest.fixture(autouse=True, scope="module")
def _registered() -> None:
    if "simguard-test/NanEnv-v0" not in gym.registry:
        gym.register("simguard-test/NanEnv-v0", entry_point=NanEnv)


@pytest.mark.parametrize("policy", ["alert", "quarantine"])
def test_nan_transition_is_kept_out_and_recorded(make_run: Callable[..., Run],
                                                 policy: str) -> None:
    run = make_run(env_id="simguard-test/NanEnv-v0", on_violation=policy)
    run.step(300)
    found = run.violations()
    assert found and all(v.violation.detector == "non_finite" for v in found)
    assert not set(v.frame for v in found) & set(run.replay_frames())
    held = run.replay.export(run.replay.start, run.replay.added)
    assert np.isfinite(held["obs"]).all() and np.isfinite(held["next_obs"]).all()
    run.close()
    again = Run.open(run.storage.data_dir, run.id)
    n = again.storage.db.rows("SELECT COUNT(*) FROM quarantine")[0][0]
    assert n == len(found)
    returns = again.storage.db.rows("SELECT episode_return FROM metrics")
    assert returns and all(r[0] is not None for r in returns)
    again.step(50)
    again.close()


def test_nan_transition_triggers_rollback(make_run: Callable[..., Run]) -> None:
    run = make_run(env_id="simguard-test/NanEnv-v0", on_violation="rollback")
    run.step(300)
    assert run.restores() and all(r.reason == "violation" for r in run.restores())
    assert np.isfinite(run.replay.export(run.replay.start, run.replay.added)["obs"]).all()

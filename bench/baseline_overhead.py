"""The guard's cost against the simplest check a user would write, on the same env and actions.

The baseline is the ten-line wrapper of dm_control and SB3's VecCheckNan: NaN or huge values in
the observation and reward, and MuJoCo's warning counters diffed around the step. Both are
timed on the same actions in the same process, best of 15 blocks of this thread's CPU time
(blind to time spent waiting for a core on a shared machine).

    python -m bench.baseline_overhead [--models dmc/point_mass,dmc/cartpole,...] [--json F]
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

DEFAULT = ("dmc/point_mass", "dmc/pendulum", "dmc/cartpole", "dmc/cheetah", "dmc/walker",
           "Hopper-v5", "Humanoid-v5")


class NanCheck(gym.Wrapper):
    """NaN/Inf in observation or reward, or a MuJoCo warning during the step."""

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        before = self.unwrapped.data.warning.number.copy()
        obs, reward, terminated, truncated, info = self.env.step(action)
        bad = (not np.isfinite(obs).all() or not np.isfinite(reward)
               or bool((self.unwrapped.data.warning.number != before).any()))
        info["violations"] = ["non-finite or warning"] if bad else []
        return obs, reward, terminated, truncated, info


def _make(name: str) -> gym.Env:
    if "/" in name:
        from bench.robots import make_env

        return make_env(name)
    return gym.make(name)


def measure(name: str, steps: int = 2000, blocks: int = 15) -> dict[str, Any]:
    from detectors import PhysicsGuard

    envs = {"raw": _make(name), "nan check": NanCheck(_make(name)),
            "guard": PhysicsGuard(_make(name))}
    low, high = envs["raw"].action_space.low, envs["raw"].action_space.high
    actions = np.random.default_rng(0).uniform(low, high, size=(steps, low.size))
    best = dict.fromkeys(envs, np.inf)
    for env in envs.values():
        env.reset(seed=1)
    for _ in range(blocks):
        for key, env in envs.items():
            t0 = time.thread_time_ns()
            for a in actions:
                _, _, terminated, truncated, _ = env.step(a)
                if terminated or truncated:
                    env.reset(seed=1)
            best[key] = min(best[key], (time.thread_time_ns() - t0) / steps / 1e3)
    for env in envs.values():
        env.close()
    raw = best["raw"]
    return {"model": name, "us": best,
            "nan_check_overhead": best["nan check"] / raw - 1.0,
            "guard_overhead": best["guard"] / raw - 1.0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", default=",".join(DEFAULT))
    parser.add_argument("--json")
    args = parser.parse_args()
    rows = [measure(m) for m in args.models.split(",")]
    print(f"{'model':18} {'raw us':>7} {'nan check':>10} {'guard':>8}")
    for r in rows:
        print(f"{r['model']:18} {r['us']['raw']:7.1f} {r['nan_check_overhead']:+10.0%} "
              f"{r['guard_overhead']:+8.0%}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()

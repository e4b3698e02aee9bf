"""The guard's cost on env.step, measured by interleaved blocks (shared by the benchmarks).

Raw and guarded env are stepped with the same actions and reset seeds, in alternating order
per block so that drift (thermal, other processes) hits both alike; the number is the median
over blocks of guard/raw - 1. Only `env.step` is timed. The envs come from a factory, so any
MuJoCo env works: a registered gymnasium id or a model of the robot corpus.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np


def measure_overhead(make_env: Callable[[], gym.Env], blocks: int, block_steps: int,
                     seed: list[int], config: Any = None, label: str = "",
                     baseline_config: Any = None) -> dict[str, Any]:
    """Guard vs raw env.step time on the same actions and reset seeds, interleaved in blocks
    (the order alternates per block so that drift hits both alike); median over blocks.

    `make_env` is called twice (raw, and the env the guard wraps); trajectories are checked
    bit-identical at the end of every block. With `baseline_config` the "raw" env is guarded
    too, with that config: the cost of what `config` adds over it."""
    from detectors import PhysicsGuard  # the library under test; imported where it is used

    raw = make_env() if baseline_config is None else PhysicsGuard(make_env(), baseline_config)
    guarded = PhysicsGuard(make_env(), config)
    rng = np.random.default_rng(seed)
    low, high = raw.action_space.low, raw.action_space.high
    reset_seeds = [int(s) for s in rng.integers(2**31, size=blocks * block_steps + 1)]
    used = {id(raw): 0, id(guarded): 0}
    last_obs: dict[int, Any] = {}
    for env in (raw, guarded):
        last_obs[id(env)], _ = env.reset(seed=reset_seeds[0])
    per_block: dict[str, list[float]] = {"raw": [], "guard": [], "raw_cpu": [], "guard_cpu": []}
    identical = True
    for b in range(blocks):
        actions = rng.uniform(low, high, size=(block_steps, low.size))
        order = (raw, guarded) if b % 2 == 0 else (guarded, raw)
        for env in order:
            wall = cpu = 0
            for a in actions:
                t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
                obs, _, term, trunc, _ = env.step(a)
                cpu += time.thread_time_ns() - c0
                wall += time.perf_counter_ns() - t0
                if term or trunc:
                    used[id(env)] += 1
                    obs, _ = env.reset(seed=reset_seeds[used[id(env)]])
                last_obs[id(env)] = obs
            name = "raw" if env is raw else "guard"
            per_block[name].append(wall / block_steps / 1000.0)
            per_block[name + "_cpu"].append(cpu / block_steps / 1000.0)
        identical &= bool(np.array_equal(last_obs[id(raw)], last_obs[id(guarded)]))
    raw.close()
    guarded.close()
    r, g = np.array(per_block["raw"]), np.array(per_block["guard"])
    return {"env": label, "blocks": blocks, "block_steps": block_steps,
            "raw_us": float(np.median(r)), "guard_us": float(np.median(g)),
            "overhead": float(np.median(g / r - 1.0)),
            "overhead_p10_p90": [float(x) for x in np.percentile(g / r - 1.0, [10, 90])],
            # Fastest block of each: what the code costs when it had the cores to itself.
            "overhead_fastest_blocks": float(g.min() / r.min() - 1.0),
            # CPU time of this thread: blind to time spent descheduled by other processes.
            "overhead_cpu": float(np.median(np.array(per_block["guard_cpu"])
                                            / np.array(per_block["raw_cpu"]) - 1.0)),
            "raw_cpu_us": float(np.median(per_block["raw_cpu"])),
            "trajectories_identical": identical,
            # Other processes share these cores: a high load makes the numbers noisy.
            "load_average_1min": os.getloadavg()[0]}

"""The capsule ring's cost on env.step (Hopper-v5, Humanoid-v5): guard with the ring against
the same guard without it, by bench/overhead.py's interleaved blocks; target <= 2%.

    .venv/bin/python -m bench.capsule_overhead [--blocks 30] [--block-steps 300]

Prints one JSON line per env: `ring_overhead` (median over blocks of with/without - 1, also
in thread CPU time) and `ring_us` (the ring's microseconds per step) over `raw_step_us`
(the unguarded env.step, from a second, raw-vs-guard measurement). On shared cores the
block medians of a ~1 us difference are noisy; `push_us` times StateRing.push alone in thread
CPU time (median of 20 runs of 2000 calls): the ring's per-step work on the numpy path, and an
upper bound for the native one, where the snapshot read pushes the ring in C within the same
call; `push_over_raw_step` sets it against the raw env.step's CPU time.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np

from bench.overhead import measure_overhead
from detectors import GuardConfig, PhysicsGuard

ENVS = ("Hopper-v5", "Humanoid-v5")


def push_us(env_id: str, seed: int) -> float:
    """Median thread-CPU microseconds of one StateRing.push (mj_getState + action copy)."""
    guard = PhysicsGuard(gym.make(env_id), GuardConfig(capsule_before=30, capsule_after=10))
    guard.reset(seed=seed)
    ring, action = guard.ring, np.zeros(guard.action_space.shape)
    assert ring is not None
    runs = []
    for _ in range(20):
        t0 = time.thread_time_ns()
        for _ in range(2000):
            ring.push(action)
        runs.append((time.thread_time_ns() - t0) / 2000 / 1000.0)
    guard.close()
    return float(np.median(runs))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--blocks", type=int, default=30)
    ap.add_argument("--block-steps", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    ring = GuardConfig(capsule_before=30, capsule_after=10)
    no_ring = GuardConfig(capsule_before=0, capsule_after=0)
    for env_id in ENVS:
        def make(env_id: str = env_id) -> gym.Env:
            return gym.make(env_id)
        with_ring = measure_overhead(make, args.blocks, args.block_steps, [args.seed, 1],
                                     ring, env_id, baseline_config=no_ring)
        raw = measure_overhead(make, max(4, args.blocks // 3), args.block_steps,
                               [args.seed, 2], no_ring, env_id)
        ring_us = with_ring["guard_us"] - with_ring["raw_us"]
        push = push_us(env_id, args.seed)
        print(json.dumps({
            "env": env_id, "ring_overhead": round(with_ring["overhead"], 4),
            "ring_overhead_p10_p90": [round(x, 4) for x in with_ring["overhead_p10_p90"]],
            "ring_overhead_cpu": round(with_ring["overhead_cpu"], 4),
            "guard_no_ring_us": round(with_ring["raw_us"], 2),
            "guard_ring_us": round(with_ring["guard_us"], 2),
            "ring_us": round(ring_us, 2), "raw_step_us": round(raw["raw_us"], 2),
            "ring_over_raw_step": round(ring_us / raw["raw_us"], 4),
            "push_us": round(push, 3), "raw_step_cpu_us": round(raw["raw_cpu_us"], 2),
            "push_over_raw_step": round(push / raw["raw_cpu_us"], 4),
            "trajectories_identical": with_ring["trajectories_identical"],
            "load_average_1min": with_ring["load_average_1min"]}))


if __name__ == "__main__":
    main()

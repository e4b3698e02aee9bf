"""What the guard and Storage cost on Hopper-v5 frames per second.

`python bench/speed_hopper_overhead.py [--frames 6000] [--repeats 3] [--json F]`

Three loops with the same learner, replay memory, hyperparameters and seed, alternating:
- bare: env + Learner + ReplayMemory written out directly (what one would write without
  simguard: no guard, no blocks, no checkpoints),
- storage: `Run` with the guard off (blocks, weight snapshots, a fsynced checkpoint with its
  digest every block),
- guard+storage: `Run` as shipped (guard on, the default for MuJoCo).
Overhead = 1 - fps(guard+storage) / fps(bare); target <= 15%. The replay capacity is 5,000 so
that within the measured frames the memory is full and every storage path runs (block writes,
W_j snapshots at eviction, checkpoints); digest cost does not grow with capacity (cached
block hashes), so a larger memory costs the same per frame.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from service import Run, RunConfig
from service.envs import make_env
from service.learner import ActionCodec, Learner
from service.records import Transition
from service.replay import ReplayMemory
from service.state import Generators


def config(guard: bool) -> RunConfig:
    return RunConfig(env_id="Hopper-v5", seed=1, hidden_sizes=(256, 256), batch_size=64,
                     replay_capacity=5_000, block_size=1_000, learning_starts=1_000,
                     train_every=4, target_update_every=1_000, action_bins=5, guard=guard)


def bare(frames: int) -> float:
    cfg = config(guard=False)
    env, _ = make_env(cfg)
    gens = Generators(cfg.seed)
    codec = ActionCodec.for_space(env.action_space, cfg.action_bins)
    learner = Learner(cfg, int(np.prod(env.observation_space.shape)), codec, gens.torch)
    replay = ReplayMemory(cfg.replay_capacity, env.observation_space.shape, codec.dims,
                          cfg.block_size)
    obs, _ = env.reset(seed=1)
    obs = np.asarray(obs, np.float32)
    episode = 0
    t0 = time.perf_counter()
    for frame in range(frames):
        action = learner.act(obs, frame, gens.explore)
        nxt, reward, term, trunc, _ = env.step(codec.to_env(action))
        nxt = np.asarray(nxt, np.float32)
        replay.add(Transition(obs, action, float(reward), nxt, term, trunc, frame, episode))
        obs = nxt
        if term or trunc:
            obs = np.asarray(env.reset()[0], np.float32)
            episode += 1
        f = frame + 1
        if f >= cfg.learning_starts and f % cfg.train_every == 0:
            learner.update(replay.sample(cfg.batch_size, gens.sample))
        if f >= cfg.learning_starts and f % cfg.target_update_every == 0:
            learner.sync_target()
    return frames / (time.perf_counter() - t0)


def with_run(frames: int, guard: bool) -> float:
    with tempfile.TemporaryDirectory() as d, Run.create(config(guard), d) as run:
        t0 = time.perf_counter()
        run.step(frames)
        return frames / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=8_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    torch.set_num_threads(1)
    rows: dict[str, list[float]] = {"bare": [], "storage": [], "guard+storage": []}
    for rep in range(args.repeats):
        rows["bare"].append(bare(args.frames))
        rows["storage"].append(with_run(args.frames, guard=False))
        rows["guard+storage"].append(with_run(args.frames, guard=True))
        print(f"repeat {rep}: " + ", ".join(f"{k} {v[-1]:,.0f} fps" for k, v in rows.items()),
              file=sys.stderr)
    med = {k: statistics.median(v) for k, v in rows.items()}
    result: dict[str, Any] = {
        "env": "Hopper-v5", "frames": args.frames, "fps": rows, "fps_median": med,
        "overhead_storage": 1 - med["storage"] / med["bare"],
        "overhead_guard_storage": 1 - med["guard+storage"] / med["bare"], "target": 0.15}
    result["target_met"] = result["overhead_guard_storage"] <= 0.15
    print(f"\n{'loop':14s} {'fps (median)':>12s} {'overhead':>9s}")
    for k, v in med.items():
        print(f"{k:14s} {v:12,.0f} {1 - v / med['bare']:9.1%}")
    print(json.dumps(result, indent=2))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()

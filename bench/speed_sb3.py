"""Frames per second of simguard's DQN against Stable-Baselines3's DQN on CartPole-v1.

`python bench/speed_sb3.py [--frames 20000] [--repeats 3] [--json F]`

The same hyperparameters for both (vanilla DQN, Huber loss, Adam, [64, 64] MLP, train every
4 frames, batch 64, target sync every 500, epsilon 1 -> 0.05 over 10k frames, grad-norm 10),
one torch thread each, runs alternating (ours, SB3, ours, SB3, ...) so that load on the machine
hits both alike. simguard's time includes its storage (a checkpoint and block every 1,000
frames, fsynced); the guard is off (CartPole is not MuJoCo). Prints a table and JSON.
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

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from service import Run, RunConfig

HP: dict[str, Any] = dict(lr=1e-3, batch_size=64, hidden=(64, 64), buffer=50_000,
                          learning_starts=1_000, train_every=4, target_update=500, gamma=0.99,
                          eps_end=0.05, eps_frames=10_000, max_grad_norm=10.0)


def ours(frames: int, seed: int) -> float:
    cfg = RunConfig(
        env_id="CartPole-v1", seed=seed, algo="dqn", loss="huber", lr=HP["lr"],
        batch_size=HP["batch_size"], hidden_sizes=HP["hidden"], replay_capacity=HP["buffer"],
        block_size=1_000, learning_starts=HP["learning_starts"], train_every=HP["train_every"],
        target_update_every=HP["target_update"], gamma=HP["gamma"], epsilon_start=1.0,
        epsilon_end=HP["eps_end"], epsilon_decay_frames=HP["eps_frames"],
        max_grad_norm=HP["max_grad_norm"])
    with tempfile.TemporaryDirectory() as d:
        run = Run.create(cfg, d)
        t0 = time.perf_counter()
        run.step(frames)
        dt = time.perf_counter() - t0
        run.close()
    return frames / dt


def sb3(frames: int, seed: int) -> float:
    from stable_baselines3 import DQN

    model = DQN(
        "MlpPolicy", "CartPole-v1", learning_rate=HP["lr"], buffer_size=HP["buffer"],
        learning_starts=HP["learning_starts"], batch_size=HP["batch_size"], tau=1.0,
        gamma=HP["gamma"], train_freq=HP["train_every"], gradient_steps=1,
        target_update_interval=HP["target_update"],
        exploration_fraction=HP["eps_frames"] / frames, exploration_initial_eps=1.0,
        exploration_final_eps=HP["eps_end"], max_grad_norm=HP["max_grad_norm"],
        policy_kwargs=dict(net_arch=list(HP["hidden"])), seed=seed, device="cpu", verbose=0)
    t0 = time.perf_counter()
    model.learn(total_timesteps=frames)
    return frames / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    torch.set_num_threads(1)
    pairs = []
    for rep in range(args.repeats):
        a = ours(args.frames, seed=rep + 1)
        b = sb3(args.frames, seed=rep + 1)
        pairs.append({"repeat": rep, "simguard_fps": a, "sb3_fps": b, "ratio": a / b})
        print(f"repeat {rep}: simguard {a:,.0f} fps, SB3 {b:,.0f} fps, ratio {a / b:.2f}",
              file=sys.stderr)
    med_a = statistics.median(p["simguard_fps"] for p in pairs)
    med_b = statistics.median(p["sb3_fps"] for p in pairs)
    result = {"env": "CartPole-v1", "frames": args.frames, "hyperparameters": HP,
              "torch_threads": 1, "pairs": pairs, "simguard_fps_median": med_a,
              "sb3_fps_median": med_b, "ratio_of_medians": med_a / med_b,
              "target_ratio": 1.5, "goal_ratio": 3.0}
    print(f"\n{'':10s} {'fps (median)':>14s}\n{'simguard':10s} {med_a:14,.0f}\n"
          f"{'SB3 DQN':10s} {med_b:14,.0f}\nratio {med_a / med_b:.2f} (target >= 1.5, goal 3)")
    print(json.dumps(result, indent=2, default=list))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2, default=list))


if __name__ == "__main__":
    main()

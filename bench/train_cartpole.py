"""CartPole-v1 learning: mean evaluation return >= 475 within 100k frames, 5 seeds; and the
seed paper's Huber-against-MSE comparison (frames to solve, same 5 seeds).

`python bench/train_cartpole.py [--seeds 1,2,3,4,5] [--losses huber,mse] [--frames 100000]
 [--json F]`

Evaluation: every 2,500 frames, 10 greedy episodes in a separate env with its own seeds;
"solved" = the first evaluation whose mean return is >= 475 (training stops there).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path
from typing import Any

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.train_common import train_until
from service import RunConfig

HP: dict[str, Any] = dict(
    algo="double_dqn", lr=5e-4, batch_size=64, hidden_sizes=(128, 128), gamma=0.99,
    replay_capacity=50_000, block_size=1_000, learning_starts=1_000, train_every=1,
    target_update_every=500, epsilon_start=1.0, epsilon_end=0.02, epsilon_decay_frames=10_000)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2,3,4,5")
    ap.add_argument("--losses", default="huber,mse")
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    torch.set_num_threads(1)
    seeds = [int(s) for s in args.seeds.split(",")]
    out: dict[str, Any] = {"env": "CartPole-v1", "hyperparameters": HP, "max_frames": args.frames,
                           "threshold": 475, "losses": {}}
    for loss in args.losses.split(","):
        curves = []
        for seed in seeds:
            cfg = RunConfig(env_id="CartPole-v1", seed=seed, loss=loss, **HP)
            c = train_until(cfg, args.frames, eval_every=2_500, eval_episodes=10,
                            threshold=475)
            curves.append(c)
            print(f"{loss} seed {seed}: solved at {c.solved_at} ({c.seconds:.0f} s)",
                  file=sys.stderr)
        solved = [c.solved_at for c in curves if c.solved_at is not None]
        out["losses"][loss] = {
            "curves": [c.to_dict() for c in curves], "solved": len(solved),
            "frames_to_solve": [c.solved_at for c in curves],
            "median_frames_to_solve": statistics.median(solved) if solved else None}
    print(f"\n{'loss':6s} {'solved':>7s} {'median frames':>14s}  frames to solve per seed")
    for loss, r in out["losses"].items():
        print(f"{loss:6s} {r['solved']:>4d}/{len(seeds)} {r['median_frames_to_solve']!s:>14s}"
              f"  {r['frames_to_solve']}")
    huber = out["losses"].get("huber")
    if huber:
        out["target_met"] = huber["solved"] >= 4
    print(json.dumps({k: v for k, v in out.items() if k != "losses"} | {
        "summary": {k: {"solved": v["solved"], "frames_to_solve": v["frames_to_solve"]}
                    for k, v in out["losses"].items()}}, indent=2))
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()

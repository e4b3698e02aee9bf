"""InvertedPendulum-v5 (MuJoCo's cart-pole) with the physics guard on: mean evaluation return
>= 950. The Box action (one dimension, [-3, 3]) is discretised into `action_bins` values.

`python bench/train_inverted_pendulum.py [--seeds 1] [--frames 150000] [--json F]`

Evaluation: every 5,000 frames, 10 greedy episodes (up to 1,000 steps each) in a separate,
unguarded env with its own seeds; solved = the first evaluation with mean return >= 950.
The guard's violations and any rollbacks during training are reported.
"""

from __future__ import annotations

import argparse
import json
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
    target_update_every=500, epsilon_start=1.0, epsilon_end=0.02, epsilon_decay_frames=10_000,
    action_bins=7, guard=True, on_violation="rollback")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1")
    ap.add_argument("--frames", type=int, default=150_000)
    ap.add_argument("--on-violation", default="rollback",
                    choices=["rollback", "quarantine", "alert"])
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    hp = {**HP, "on_violation": args.on_violation}
    torch.set_num_threads(1)
    curves = []
    for seed in (int(s) for s in args.seeds.split(",")):
        cfg = RunConfig(env_id="InvertedPendulum-v5", seed=seed, **hp)
        c = train_until(cfg, args.frames, eval_every=5_000, eval_episodes=10, threshold=950)
        curves.append(c)
        print(f"seed {seed}: solved at {c.solved_at}, violations {c.by_detector}, "
              f"restores {c.restores} ({c.seconds:.0f} s)", file=sys.stderr)
    print(f"\n{'seed':>4s} {'solved at':>10s} {'best eval':>10s} {'violations':>10s} "
          f"{'restores':>8s}")
    for c in curves:
        best = max(p[1] for p in c.points)
        print(f"{c.seed:4d} {c.solved_at!s:>10s} {best:10.1f} {c.violations:10d} "
              f"{c.restores:8d}")
    out = {"env": "InvertedPendulum-v5", "hyperparameters": hp, "threshold": 950,
           "max_frames": args.frames, "curves": [c.to_dict() for c in curves],
           "solved": sum(c.solved_at is not None for c in curves)}
    print(json.dumps({k: v for k, v in out.items() if k != "curves"}
                     | {"solved_at": [c.solved_at for c in curves]}, indent=2))
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()

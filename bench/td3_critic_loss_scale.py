"""Does TD3's halved critic loss explain simguard's HalfCheetah gap to SB3? One run of
bench/mujoco_learners.py's `one ours td3 ENV SEED FRAMES`, with simguard's critic loss doubled
to SB3's TD3 sum (bench/td3_update_vs_sb3.py shows that factor is the one difference of the
update), a JSON line appended to OUT.

    python bench/td3_critic_loss_scale.py docs/td3_critic_loss_sum_runs.jsonl 0 \
        [--env HalfCheetah-v5] [--frames 50000]

The loss is swapped in this process only (`td3_critic_loss_times`); nothing in service/
changes.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("out", type=Path)
    parser.add_argument("seed", type=int)
    parser.add_argument("--env", default="HalfCheetah-v5")
    parser.add_argument("--frames", type=int, default=50_000)
    args = parser.parse_args()

    from bench.mujoco_learners import one_run
    from bench.td3_update_vs_sb3 import td3_critic_loss_times

    with td3_critic_loss_times(2.0):
        row = {**one_run("ours", "td3", args.env, args.seed, args.frames), "critic_loss": "sum"}
    with args.out.open("a") as f:
        f.write(json.dumps(row) + "\n")
    print(json.dumps({k: v for k, v in row.items() if k != "eval_returns"}), flush=True)


if __name__ == "__main__":
    main()

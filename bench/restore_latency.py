"""Restore latency against frames rewound and against replay capacity (exact and paper mode).

`python bench/restore_latency.py [--capacities 10000,50000,100000]
 [--rewinds 500,1000,2000,5000,10000] [--repeats 5] [--json F]`

For each capacity a CartPole-v1 run collects capacity + 12,000 frames (training every 8
frames, so the checkpoints hold real Adam state), so the ring is full and long rewinds need
evicted blocks back from disk. Each measurement: restore to now - R (wall time of
`run.restore`, the commit's fsync included; also the part before the commit, which is what
depends on R and capacity; fsync latency is the noisy rest), then collect R frames again.
Target: restoring 2,000 frames with a 100,000-transition memory <= 100 ms; 10k -> 100k
within 3x.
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

BLOCK = 1_000


def latency_config(capacity: int) -> RunConfig:
    """The run both restore-latency benches restore: CartPole DQN at `capacity`."""
    return RunConfig(env_id="CartPole-v1", seed=1, hidden_sizes=(64, 64),
                     replay_capacity=capacity, block_size=BLOCK, learning_starts=1_000,
                     train_every=8, retention_bytes=1 << 34)


def timed_restores(run: Run, rewinds: list[int], repeats: int,
                   mode: str) -> dict[int, dict[str, Any]]:
    """Per rewind of R frames: restore R frames back, then collect them again, `repeats`
    times; median and max wall ms of `run.restore` (its commit included), the median of the
    part before the commit, and the frames each discarded."""
    out: dict[int, dict[str, Any]] = {}
    for r in rewinds:
        times, before_commit, discarded = [], [], []
        for _ in range(repeats):
            level = run.frame
            t0 = time.perf_counter()
            report = run.restore(level - r, mode=mode)
            times.append(time.perf_counter() - t0)
            before_commit.append(report.seconds)
            discarded.append(report.frames_discarded)
            run.step(level - run.frame)  # collect the rewound frames again
        out[r] = {"median_ms": 1e3 * statistics.median(times), "max_ms": 1e3 * max(times),
                  "median_ms_before_commit": 1e3 * statistics.median(before_commit),
                  "frames_discarded": discarded}
    return out


def measure(capacity: int, rewinds: list[int], repeats: int, mode: str) -> dict[str, Any]:
    out: dict[str, Any] = {"capacity": capacity, "mode": mode}
    with tempfile.TemporaryDirectory() as d, Run.create(latency_config(capacity), d) as run:
        run.step(capacity + 12_000)
        out["stored_bytes"] = run.storage.total_bytes()
        out["replay_bytes"] = run.replay.nbytes
        out["rewinds"] = timed_restores(run, rewinds, repeats, mode)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--capacities", default="10000,50000,100000")
    ap.add_argument("--rewinds", default="500,1000,2000,5000,10000")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--modes", default="exact,paper")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    torch.set_num_threads(1)
    caps = [int(x) for x in args.capacities.split(",")]
    rewinds = [int(x) for x in args.rewinds.split(",")]
    results = [measure(c, rewinds, args.repeats, m) for m in args.modes.split(",") for c in caps]
    print(f"\n{'mode':6s} {'capacity':>9s} " + " ".join(f"{r:>9d}" for r in rewinds)
          + "   (median ms to restore R frames)")
    for res in results:
        print(f"{res['mode']:6s} {res['capacity']:9d} "
              + " ".join(f"{res['rewinds'][r]['median_ms']:9.1f}" for r in rewinds)
              + f"   replay {res['replay_bytes'] / 2**20:.1f} MiB,"
              f" stored {res['stored_bytes'] / 2**20:.1f} MiB")
    print("before the commit's fsync (the part that depends on R and capacity):")
    for res in results:
        print(f"{res['mode']:6s} {res['capacity']:9d} " + " ".join(
            f"{res['rewinds'][r]['median_ms_before_commit']:9.1f}" for r in rewinds))
    summary: dict[str, Any] = {"results": results}
    exact = {r["capacity"]: r for r in results if r["mode"] == "exact"}
    if 100_000 in exact and 2_000 in rewinds:
        ms = exact[100_000]["rewinds"][2_000]["median_ms"]
        summary["exact_2000_at_100k_ms"] = ms
        summary["target_100ms_met"] = ms <= 100
    if 10_000 in exact and 100_000 in exact:
        for key in ("median_ms", "median_ms_before_commit"):
            ratios = {r: exact[100_000]["rewinds"][r][key] / exact[10_000]["rewinds"][r][key]
                      for r in rewinds}
            summary[f"ratio_100k_over_10k_{key}"] = ratios
            summary[f"within_3x_{key}"] = all(v <= 3 for v in ratios.values())
    print(json.dumps(summary, indent=2))
    if args.json:
        args.json.write_text(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()

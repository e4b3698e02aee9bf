"""The most simguard's SAC or TD3 could gain on SB3's: one update's matrix products, timed
alone, against both sides' frame times.

Both sides run the same network products each update (SB3 a few more: its actor's loss also
computes the critics' weight gradients), so no rewrite of the rest can make a simguard frame
shorter than those products plus the work outside the update (env step, replay, acting,
storage). The ratio's ceiling is SB3's frame time over that sum.

`python bench/learner_floor.py --threads 1` (and `--threads 2`): for each algo, records every
mm/addmm/bmm/baddbmm that `policy_delay` updates of simguard's learner dispatch (shapes,
strides, scalars; TorchDispatchMode, so autograd's backward products are included), then in
each of `--segments` rounds times a segment of a simguard Run and one of SB3's model after
learning starts (bench/mujoco_learners.py's configs, rl-zoo's hyperparameters), a block of the
learner's updates (the native one where service/learner/native builds, as the Run's), the same
block of its Python update (`native_update=False`), and each recorded product replayed alone
with perf_counter (best of a few rounds, hot caches: the products' time inside an update is at
least this, so the ceiling is an upper bound). Writes docs/learners_mujoco_floor.json
(`_{n}threads` appended for n > 1).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

FLOOR = ROOT / "docs" / "learners_mujoco_floor.json"
PRODUCT_OPS = ("mm", "addmm", "bmm", "baddbmm")


@dataclass(frozen=True)
class Product:
    """One matrix-product call as dispatched: the op, each tensor argument's (sizes, strides)
    in order, and the scalar keyword arguments (beta, alpha)."""

    op: str
    tensors: tuple[tuple[tuple[int, ...], tuple[int, ...]], ...]
    scalars: tuple[tuple[str, float], ...]

    @property
    def flops(self) -> int:
        *_, (a, _), (b, _) = self.tensors
        batch = a[0] if len(a) == 3 else 1
        return 2 * batch * a[-2] * a[-1] * b[-1]


def record_products(fn: Callable[[], Any]) -> list[Product]:
    """Every product `fn` dispatches, forward and backward, in order."""
    import torch
    from torch.utils._python_dispatch import TorchDispatchMode

    seen: list[Product] = []

    class Recorder(TorchDispatchMode):
        def __torch_dispatch__(self, func: Any, types: Any, args: Any = (),
                               kwargs: Any = None) -> Any:
            kwargs = kwargs or {}
            name = func.overloadpacket.__name__
            if name in PRODUCT_OPS:
                tensors = tuple((tuple(a.shape), tuple(a.stride())) for a in args
                                if isinstance(a, torch.Tensor))
                scalars = tuple(sorted((k, float(v)) for k, v in kwargs.items()
                                       if isinstance(v, int | float)))
                seen.append(Product(name, tensors, scalars))
            return func(*args, **kwargs)

    with Recorder():
        fn()
    return seen


def time_product(product: Product, rounds: int = 3, calls: int = 30) -> float:
    """Seconds one call of `product` takes on tensors of its sizes and strides (best round)."""
    import torch

    gen = torch.Generator().manual_seed(0)
    args = []
    for size, stride in product.tensors:
        t = torch.empty_strided(size, stride)
        t.copy_(torch.randn(size, generator=gen))
        args.append(t)
    op = getattr(torch.ops.aten, product.op).default
    kwargs = dict(product.scalars)
    for _ in range(3):
        op(*args, **kwargs)
    best = float("inf")
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(calls):
            op(*args, **kwargs)
        best = min(best, (time.perf_counter() - t0) / calls)
    return best


def _learner_and_batches(algo: str, env_id: str, n_batches: int, native_update: bool = True
                         ) -> tuple[Any, list[Any]]:
    import gymnasium as gym
    import torch

    from bench.mujoco_learners import ours_config
    from service.learner import ActionCodec, make_learner
    from service.replay import Batch

    config = ours_config(algo, env_id, 0, 20_000)
    env = gym.make(env_id)
    obs_dim = int(np.prod(env.observation_space.shape))
    codec = ActionCodec.for_space(env.action_space, config.action_bins)
    env.close()
    learner = make_learner(config, obs_dim, codec, torch.Generator().manual_seed(0),
                           native_update=native_update)
    rng = np.random.default_rng(0)
    batch_size = config.batch_size
    batches = [Batch(rng.standard_normal((batch_size, obs_dim)).astype(np.float32),
                     rng.uniform(-1, 1, (batch_size, codec.dims)).astype(np.float32),
                     rng.standard_normal(batch_size).astype(np.float32),
                     rng.standard_normal((batch_size, obs_dim)).astype(np.float32),
                     rng.random(batch_size) < 0.01)
               for _ in range(n_batches)]
    return learner, batches


def measure(algo: str, env_id: str, threads: int, segments: int,
            segment_frames: int) -> dict[str, Any]:
    """Per round, one after the other so that the host's load hits each alike: a segment of a
    simguard Run, one of SB3's model (both after learning starts, as bench/mujoco_learners.py
    speed), a block of updates of a separate simguard learner, the same block of its Python
    update, and the replay of its recorded products. Medians over the rounds, in ms a frame
    (one update a frame), and each round's."""
    import torch

    from bench.mujoco_learners import HP, past_learning_starts

    per = int(HP[algo].get("policy_delay", 1))
    learner, batches = _learner_and_batches(algo, env_id, 64)
    python, _ = _learner_and_batches(algo, env_id, 64, native_update=False)
    for b in batches:  # past Adam's first steps
        learner.update(b)
        python.update(b)
    # recorded on one thread: the same products whatever the count, but on more than one the
    # native update dispatches the critics' from OpenMP's threads, which a (thread-local)
    # dispatch mode does not see
    torch.set_num_threads(1)
    try:
        products = record_products(lambda: [learner.update(b) for b in batches[:per]])
    finally:
        torch.set_num_threads(threads)
    times: dict[str, list[float]] = {"products_ms": [], "update_ms": [], "python_update_ms": [],
                                     "ours_frame_ms": [], "sb3_frame_ms": []}
    with past_learning_starts(algo, env_id, threads, segments * segment_frames) as (run, model):
        for _ in range(segments):
            t0 = time.perf_counter()
            run.step(segment_frames)
            times["ours_frame_ms"].append((time.perf_counter() - t0) / segment_frames * 1e3)
            t0 = time.perf_counter()
            model.learn(segment_frames, reset_num_timesteps=False)
            times["sb3_frame_ms"].append((time.perf_counter() - t0) / segment_frames * 1e3)
            t0 = time.perf_counter()
            for b in batches:
                learner.update(b)
            times["update_ms"].append((time.perf_counter() - t0) / len(batches) * 1e3)
            t0 = time.perf_counter()
            for b in batches:
                python.update(b)
            times["python_update_ms"].append((time.perf_counter() - t0) / len(batches) * 1e3)
            times["products_ms"].append(sum(time_product(p) for p in products) / per * 1e3)
    return {"update_backend": learner.update_impl().name,
            "products_per_update": len(products) / per,
            "gflop_per_update": sum(p.flops for p in products) / per / 1e9,
            **{k: statistics.median(v) for k, v in times.items()},
            "rounds": times}


def ceiling(row: dict[str, Any]) -> dict[str, float]:
    """The measured ratio and the ratio if simguard's update were its products alone."""
    outside = max(0.0, row["ours_frame_ms"] - row["update_ms"])
    return {"outside_update_ms": outside,
            "ratio": row["sb3_frame_ms"] / row["ours_frame_ms"],
            "ceiling": row["sb3_frame_ms"] / (row["products_ms"] + outside),
            "products_share_of_sb3_frame": row["products_ms"] / row["sb3_frame_ms"]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="Hopper-v5")
    p.add_argument("--algos", nargs="+", default=["sac", "td3"], choices=["sac", "td3"])
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--segments", type=int, default=6)
    p.add_argument("--segment-frames", type=int, default=400)
    args = p.parse_args()
    import torch

    torch.set_num_threads(args.threads)
    out: dict[str, Any] = {"env": args.env, "torch_threads": args.threads, "algos": {}}
    print(f"{'algo':<5}{'products':>9}{'GFLOP':>7}{'prod ms':>9}{'update':>8}{'python':>8}"
          f"{'outside':>8}{'ours fr':>8}{'sb3 fr':>8}{'ratio':>7}{'ceiling':>8}"
          f"   (ms; {args.threads} torch thread(s), {args.env})")
    for algo in args.algos:
        row = measure(algo, args.env, args.threads, args.segments, args.segment_frames)
        row |= ceiling(row)
        out["algos"][algo] = row
        print(f"{algo:<5}{row['products_per_update']:>9.1f}{row['gflop_per_update']:>7.2f}"
              f"{row['products_ms']:>9.2f}{row['update_ms']:>8.2f}"
              f"{row['python_update_ms']:>8.2f}"
              f"{row['outside_update_ms']:>8.2f}{row['ours_frame_ms']:>8.2f}"
              f"{row['sb3_frame_ms']:>8.2f}{row['ratio']:>7.2f}{row['ceiling']:>8.2f}")
    out["load_avg"] = os.getloadavg()
    path = FLOOR if args.threads == 1 else FLOOR.with_name(
        f"{FLOOR.stem}_{args.threads}threads{FLOOR.suffix}")
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {path.relative_to(ROOT)}")


if __name__ == "__main__":
    main()

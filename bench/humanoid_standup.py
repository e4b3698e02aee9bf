"""The seed's HumanoidStandup learner: Dueling DQN with noisy nets and prioritized replay,
guarded, on HumanoidStandup-v5 (17 motors, each cut into `--bins` actions by the branching
head), against a uniformly random policy on the same evaluation episodes.

    python -m bench.humanoid_standup --frames 100000 --json docs/humanoid_standup.json

The learner regresses onto 0.1 x reward (`--reward-scale`): HumanoidStandup pays ~30 a step
for lying still, so unscaled values reach ~3,000 and the Huber loss learns them only at its
linear rate.

What it shows: the run goes (guard on, on_violation=rollback, every violation and restore
recorded), the final greedy policy's return against the random policy's (`--episodes` each,
the same env seeds, with an exact paired sign-flip test), and that a restore in the middle of
the run is exact: after training on to the end, restoring to the checkpoint at `--restore-at`
gives back that checkpoint's digest (replay memory with its priorities, weights, optimizer,
generators). Guard-off baseline: `--no-guard`.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

ENV = "HumanoidStandup-v5"
MAX_EXACT_EPISODES = 20


def config(frames: int, bins: int, guard: bool, seed: int, reward_scale: float) -> Any:
    from service import RunConfig

    return RunConfig(env_id=ENV, seed=seed, algo="dueling_dqn", noisy=True, prioritized=True,
                     per_beta_frames=frames, action_bins=bins, hidden_sizes=(256, 256),
                     lr=3e-4, batch_size=64, gamma=0.99, replay_capacity=100_000,
                     block_size=1_000, learning_starts=5_000, target_update_every=1_000,
                     epsilon_start=0.0, epsilon_end=0.0, reward_scale=reward_scale, guard=guard,
                     on_violation="rollback")


def paired_sign_flip_p(trained: list[float], random: list[float]) -> float:
    """One-sided exact p-value that the greedy policy is no better than random: the share of
    all 2^n sign assignments of the paired differences (same env seeds) whose mean is at
    least the observed one. No distribution assumed, no random draws."""
    diffs = np.asarray(trained) - np.asarray(random)
    n = len(diffs)
    if not 1 <= n <= MAX_EXACT_EPISODES:
        raise ValueError(f"episodes: the exact test enumerates 2^n assignments, n must lie in "
                         f"[1, {MAX_EXACT_EPISODES}], got {n}")
    signs = ((np.arange(2 ** n)[:, None] >> np.arange(n)) & 1) * 2 - 1
    return float(((signs * np.abs(diffs)).mean(axis=1) >= diffs.mean() - 1e-9).mean())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=100_000)
    p.add_argument("--restore-at", type=int, default=50_000)
    p.add_argument("--bins", type=int, default=3)
    p.add_argument("--episodes", type=int, default=16)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--reward-scale", type=float, default=0.1)
    p.add_argument("--no-guard", action="store_true")
    p.add_argument("--json", default="bench/results/humanoid_standup.json")
    args = p.parse_args()
    if not 0 < args.restore_at < args.frames:
        p.error(f"--restore-at must lie inside the run (0, {args.frames}), got {args.restore_at}")
    if not 1 <= args.episodes <= MAX_EXACT_EPISODES:
        p.error(f"--episodes must lie in [1, {MAX_EXACT_EPISODES}] (the exact paired test "
                f"enumerates 2^episodes assignments), got {args.episodes}")

    import gymnasium as gym

    from bench.mujoco_learners import evaluate
    from service import Run

    with tempfile.TemporaryDirectory() as data_dir:
        cfg = config(args.frames, args.bins, not args.no_guard, args.seed, args.reward_scale)
        run = Run.create(cfg, data_dir)
        start = time.perf_counter()
        run.step(args.frames)
        train_seconds = time.perf_counter() - start
        learner, gens = run.learner, run.gens
        trained = evaluate(ENV, lambda o: learner.to_env(
            learner.act(np.asarray(o, np.float32), 0, gens.explore, explore=False)),
            args.episodes)
        space = gym.make(ENV).action_space
        space.seed(args.seed)
        random = evaluate(ENV, lambda _o: space.sample(), args.episodes)

        mid = max((c for c in run.checkpoints() if c.frame <= args.restore_at),
                  key=lambda c: c.frame)
        report = run.restore(mid.frame, reason="bench: mid-run restore")
        exact = run.digest() == mid.digest
        violations, restores = run.violations(), run.restores()
        run.close()

    out = {
        "env": ENV, "frames": args.frames, "algo": "dueling_dqn + noisy + prioritized",
        "bins": args.bins, "reward_scale": args.reward_scale, "guard": not args.no_guard,
        "seed": args.seed,
        "train_seconds": train_seconds, "fps": args.frames / train_seconds,
        "trained_returns": trained, "random_returns": random,
        "trained_mean": statistics.mean(trained), "random_mean": statistics.mean(random),
        "paired_wins": int(sum(t > r for t, r in zip(trained, random, strict=True))),
        "sign_flip_p": paired_sign_flip_p(trained, random),
        "violations": len(violations),
        "restores_during_training": len(restores) - 1,
        "mid_run_restore": {"to_frame": report.checkpoint_frame,
                            "frames_discarded": report.frames_discarded,
                            "digest_equal": exact},
        "load_avg": os.getloadavg(),
    }
    print(f"{ENV}, {args.frames} frames, guard {'on' if out['guard'] else 'off'}: "
          f"{out['fps']:.0f} fps; greedy return {out['trained_mean']:.0f} "
          f"(min {min(trained):.0f}) against random {out['random_mean']:.0f} "
          f"(max {max(random):.0f}); higher on {out['paired_wins']} of {args.episodes} "
          f"paired episodes, sign-flip p = {out['sign_flip_p']:.2g}; "
          f"{out['violations']} violations, "
          f"{out['restores_during_training']} restores while training; restore to frame "
          f"{report.checkpoint_frame}: digest {'equal' if exact else 'DIFFERENT'}")
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {path}")
    if not exact:
        sys.exit(1)


if __name__ == "__main__":
    main()

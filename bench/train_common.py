"""Shared by the learning benchmarks: greedy evaluation of a run and training-until-solved."""

from __future__ import annotations

import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from service import Run, RunConfig


def evaluate(run: Run, episodes: int, seed: int) -> float:
    """Mean return of the greedy policy over `episodes` fresh episodes of a separate env
    (seeded from `seed`, never the run's own generators)."""
    env = gym.make(run.config.env_id, **run.config.env_kwargs)
    rng = np.random.default_rng(seed)
    total = 0.0
    for _ in range(episodes):
        obs, _ = env.reset(seed=int(rng.integers(2**31)))
        done = False
        while not done:
            action = run.codec.to_env(run.learner.greedy(np.asarray(obs, np.float32)))
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
    env.close()
    return total / episodes


@dataclass
class Curve:
    seed: int
    solved_at: int | None = None
    points: list[tuple[int, float]] = field(default_factory=list)
    seconds: float = 0.0
    restores: int = 0
    violations: int = 0
    by_detector: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"seed": self.seed, "solved_at": self.solved_at, "points": self.points,
                "seconds": self.seconds, "restores": self.restores,
                "violations": self.violations, "by_detector": self.by_detector}


def train_until(config: RunConfig, max_frames: int, eval_every: int, eval_episodes: int,
                threshold: float, stop_when_solved: bool = True) -> Curve:
    """Train, evaluating every `eval_every` frames; solved = first evaluation >= threshold."""
    curve = Curve(seed=config.seed)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as d, Run.create(config, d) as run:
        collected = 0
        while collected < max_frames:
            run.step(eval_every)
            collected += eval_every
            score = evaluate(run, eval_episodes, seed=10_000 + collected)
            curve.points.append((collected, score))
            if score >= threshold and curve.solved_at is None:
                curve.solved_at = collected
                if stop_when_solved:
                    break
        curve.restores = len(run.restores())
        found = run.violations()
        curve.violations = len(found)
        curve.by_detector = dict(Counter(v.violation.detector for v in found))
    curve.seconds = time.perf_counter() - t0
    return curve

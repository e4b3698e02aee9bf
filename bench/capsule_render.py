"""Render time per frame of a violation capsule (service/capsule/render.py), on a ThinWall-v0
wall crossing and on a Hopper-v5 capsule, 320x240, MuJoCo's renderer with MUJOCO_GL=egl
(set here unless given: the backend is chosen when mujoco is imported).

    .venv/bin/python -m bench.capsule_render [--repeats 3]

Prints one JSON line per env: frames, seconds per frame (median over repeats), the backend.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import argparse
import json
import time
from typing import Any

import gymnasium as gym
import numpy as np

import scenes
from detectors import GuardConfig, PhysicsGuard, Violation
from detectors.capsule import Capsule
from service.capsule.render import render_frames, unavailable


def _flag_at(frame: int) -> Any:
    def detector(prev: Any, cur: Any, action: Any) -> list[Violation]:
        return [Violation("bench_flag", frame, 2.0, "flagged")] if cur.frame == frame else []
    return detector


def thinwall_capsule() -> Capsule:
    guard = PhysicsGuard(gym.make(scenes.THINWALL_ID))
    for seed in range(20):
        guard.reset(seed=seed)
        for _ in range(100):
            _, _, term, trunc, info = guard.step(1)  # ram the wall
            hits = [v for v in info["violations"] if v.detector == "tunnelling"]
            if hits:
                for _ in range(10):
                    guard.step(1)
                guard.reset(seed=0)
                return guard.capsule(hits[0])
            if term or trunc:
                break
    raise RuntimeError("no ThinWall crossing in 20 seeds")


def hopper_capsule(seed: int) -> Capsule:
    guard = PhysicsGuard(gym.make("Hopper-v5", terminate_when_unhealthy=False),
                         GuardConfig(extra=(_flag_at(40),)))
    guard.reset(seed=seed)
    rng = np.random.default_rng(seed)
    found: list[Violation] = []
    for _ in range(51):
        found += guard.step(rng.uniform(-1, 1, 3))[4]["violations"]
    return guard.capsule(found[0])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    reason = unavailable()
    if reason is not None:
        raise SystemExit(f"cannot render here: {reason}")
    scenes.register_envs()
    for env_id, capsule in ((scenes.THINWALL_ID, thinwall_capsule()),
                            ("Hopper-v5", hopper_capsule(args.seed))):
        runs = []
        for _ in range(args.repeats):
            model = gym.make(env_id).unwrapped.model
            t0 = time.perf_counter()
            frames = render_frames(capsule, model)
            runs.append((time.perf_counter() - t0) / len(frames))
        print(json.dumps({"env": env_id, "frames": len(frames), "size": "320x240",
                          "s_per_frame": round(float(np.median(runs)), 4),
                          "mujoco_gl": os.environ["MUJOCO_GL"],
                          "load_average_1min": os.getloadavg()[0]}))


if __name__ == "__main__":
    main()

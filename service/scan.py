"""`simguard scan`: run the guard over a named environment and report what it found; with a
capsule directory, each violation's capsule (the physics around it) is written there as a file
`simguard capsule --file` replays and renders."""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np

import scenes
from detectors import DETECTOR_ORDER, GuardConfig, PhysicsGuard, Profile
from detectors.capsule import CAPSULE_AFTER, CAPSULE_BEFORE, Capsule


@dataclass
class ScanReport:
    env_id: str
    steps: int
    episodes: int
    violations: Counter[str] = field(default_factory=Counter)
    raw_us_per_step: float = 0.0
    guarded_us_per_step: float = 0.0
    capsules: list[Path] = field(default_factory=list)

    @property
    def overhead(self) -> float:
        return self.guarded_us_per_step / self.raw_us_per_step - 1.0

    def table(self) -> str:
        rows = [("env", self.env_id), ("steps", str(self.steps)),
                ("episodes", str(self.episodes))]
        rows += [(f"violations: {name}", str(self.violations.get(name, 0)))
                 for name in DETECTOR_ORDER]
        rows += [("env.step raw (us)", f"{self.raw_us_per_step:.1f}"),
                 ("env.step guarded (us)", f"{self.guarded_us_per_step:.1f}"),
                 ("guard overhead", f"{self.overhead:+.1%}")]
        if self.capsules:
            rows.append(("capsules written", f"{len(self.capsules)} in "
                                             f"{self.capsules[0].parent}"))
        width = max(len(k) for k, _ in rows)
        return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def capsule_file_name(capsule: Capsule) -> str:
    return f"capsule-{capsule.frame:08d}.safetensors"


def _write_capsules(done: list[Capsule], directory: Path, report: ScanReport) -> None:
    from service.storage.capsule_file import encode_capsule

    for c in done:
        path = directory / capsule_file_name(c)
        path.write_bytes(encode_capsule(c))
        report.capsules.append(path)


def scan(env_id: str, steps: int, seed: int = 0, zero_actions: bool = False,
         profile: Profile | None = None, detectors: tuple[str, ...] | None = None,
         capsule_dir: Path | None = None) -> ScanReport:
    """Step a raw and a guarded copy of env_id with the same actions, interleaved in blocks.
    `profile` None: the shipped one for env_id, else the model's defaults; `detectors` None:
    all. `capsule_dir`: write each violation's capsule there (created if missing)."""
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    scenes.register_envs()
    window = ({"capsule_before": CAPSULE_BEFORE, "capsule_after": CAPSULE_AFTER}
              if capsule_dir is not None else {})
    if capsule_dir is not None:
        capsule_dir.mkdir(parents=True, exist_ok=True)
    config = GuardConfig(profile=profile, detectors=detectors or DETECTOR_ORDER, **window)
    raw, guarded = gym.make(env_id), PhysicsGuard(gym.make(env_id), config)
    rng = np.random.default_rng(seed)
    space = raw.action_space
    raw.reset(seed=seed)
    guarded.reset(seed=seed)
    report = ScanReport(env_id, steps, 1)
    t_raw = t_guard = 0.0
    block = 100
    for start in range(0, steps, block):
        count = min(block, steps - start)
        if zero_actions:
            actions = [np.zeros(space.shape, dtype=space.dtype)] * count
        else:
            actions = [_sample(space, rng) for _ in range(count)]
        t0 = time.perf_counter()
        for a in actions:
            _, _, term, trunc, _ = raw.step(a)
            if term or trunc:
                raw.reset()
        t1 = time.perf_counter()
        for a in actions:
            _, _, term, trunc, info = guarded.step(a)
            report.violations.update(v.detector for v in info["violations"])
            if term or trunc:
                guarded.reset()
                report.episodes += 1
            if capsule_dir is not None and guarded.ring is not None \
                    and guarded.ring.finished:
                _write_capsules(guarded.take_capsules(), capsule_dir, report)
        t2 = time.perf_counter()
        t_raw += t1 - t0
        t_guard += t2 - t1
    report.raw_us_per_step = t_raw / steps * 1e6
    report.guarded_us_per_step = t_guard / steps * 1e6
    if capsule_dir is not None:
        guarded.end_capsules()
        _write_capsules(guarded.take_capsules(), capsule_dir, report)
    return report


def _sample(space: gym.Space, rng: np.random.Generator) -> np.ndarray:
    if isinstance(space, gym.spaces.Box):
        return rng.uniform(space.low, space.high).astype(space.dtype)
    if isinstance(space, gym.spaces.Discrete):
        return np.int64(space.start + rng.integers(space.n))
    raise TypeError(f"scan supports Box and Discrete action spaces, got {space}")

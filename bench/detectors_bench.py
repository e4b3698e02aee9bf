"""The labelled benchmark of the detectors: `python bench/detectors_bench.py [--quick] [--json F]`.

Clean running, faults injected between substeps, thin-wall tunnelling, large-timestep blow-ups
and the guard's overhead; prints a table and writes JSON. Every RNG is a
np.random.default_rng seeded from (--seed, part, env, kind); seed 0 is refused because the
profiles are calibrated on seed-0 runs.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

_HERE = Path(__file__).resolve().parent
# Run as a script, Python puts bench/ first on sys.path, where bench/scenes.py would shadow the
# top-level `scenes` package; imports must resolve against the repository root instead.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
sys.path.insert(0, str(_HERE.parent))

from bench.detectors_report import acceptance, print_table, summarise  # noqa: E402
from bench.fault_trials import Trial, run_trials  # noqa: E402
from bench.faults import KINDS, FaultInjector  # noqa: E402
from bench.overhead import measure_overhead  # noqa: E402
from bench.scenes import BlowupRun, WallShot, blowup_run, clean_run, thin_wall_suite  # noqa: E402
from detectors import GuardConfig, Profile, shipped_profile  # noqa: E402

ENVS: tuple[str, ...] = (
    "Hopper-v5", "Walker2d-v5", "HalfCheetah-v5", "Ant-v5", "Humanoid-v5", "HumanoidStandup-v5",
    "InvertedPendulum-v5", "InvertedDoublePendulum-v5", "Swimmer-v5", "Reacher-v5", "Pusher-v5",
)
PART = {"clean_random": 1, "clean_zero": 2, "faults": 3, "sweep": 4, "wall": 5, "blowup": 6,
        "overhead": 7}


@dataclass(frozen=True)
class Plan:
    random_steps: int  # clean random-action steps per env
    zero_steps: int  # clean zero-action steps per env
    trials: int  # per env and fault kind
    max_fault_step: int
    sweep_scales: tuple[float, ...]
    sweep_trials: int
    wall_speeds: tuple[float, ...]
    wall_shots: int  # per speed, timestep and integrator
    blowup_envs: tuple[str, ...]
    blowup_factors: tuple[float, ...]
    blowup_steps: int
    overhead_envs: tuple[str, ...]
    overhead_blocks: int
    overhead_block_steps: int


SPEEDS = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 15.0, 20.0, 30.0)
FULL = Plan(4000, 1000, 150, 150, (0.3, 0.1, 0.03), 30, SPEEDS, 10,
            ("Hopper-v5", "Humanoid-v5"), (5.0, 10.0), 2000,
            ("Hopper-v5", "Humanoid-v5", "Ant-v5"), 40, 250)
QUICK = Plan(500, 100, 10, 60, (0.1,), 4, SPEEDS, 1, ("Hopper-v5", "Humanoid-v5"), (5.0, 10.0),
             300, ("Hopper-v5", "Humanoid-v5"), 10, 100)
WALL_TIMESTEPS = (0.01, 0.002)
WALL_INTEGRATORS = ("Euler", "implicitfast")


def overhead(env_id: str, blocks: int, block_steps: int, seed: list[int],
             config: GuardConfig | None = None) -> dict[str, Any]:
    """Guard vs raw env.step time of one registered env (bench/overhead.py's method)."""
    return measure_overhead(lambda: gym.make(env_id), blocks, block_steps, seed, config,
                            label=env_id)


def detectors_fingerprint() -> dict[str, Any]:
    """Which detectors and profiles were measured: they are read from disk while the suite
    runs (profiles at every guard construction), so a change mid-run must be visible."""
    import detectors

    root = Path(detectors.__file__).resolve().parent
    digest = hashlib.sha256()
    files = sorted(p for p in root.rglob("*")
                   if p.suffix in (".py", ".json") and "__pycache__" not in p.parts)
    for p in files:
        digest.update(str(p.relative_to(root)).encode() + b"\0" + p.read_bytes())

    def git(*args: str) -> str:
        done = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True,
                              check=False)
        return done.stdout.strip() if done.returncode == 0 else "?"

    return {"sha256": digest.hexdigest()[:16], "files": len(files),
            "profiles": sorted(p.stem for p in (root / "profiles").glob("*.json")),
            "git_head": git("rev-parse", "--short", "HEAD"),
            "uncommitted": git("status", "--porcelain", "--", ".") not in ("", "?")}


def run(plan: Plan, seed: int, log: Any) -> dict[str, Any]:
    started = time.perf_counter()
    before = detectors_fingerprint()
    # Profiles are read once, here: the guard would otherwise re-read them from disk at every
    # construction, and a profile edited mid-run would mix two versions in one result.
    cfg = {e: GuardConfig(profile=shipped_profile(e) or Profile(model=e)) for e in ENVS}

    def note(msg: str) -> None:
        print(f"[{time.perf_counter() - started:6.1f}s] {msg}", file=log, flush=True)

    clean = []
    for e, env_id in enumerate(ENVS):
        clean.append(clean_run(env_id, False, plan.random_steps, [seed, PART["clean_random"], e],
                               cfg[env_id]))
        clean.append(clean_run(env_id, True, plan.zero_steps, [seed, PART["clean_zero"], e],
                               cfg[env_id]))
        note(f"clean {env_id}: {clean[-2]['flagged_steps']}+{clean[-1]['flagged_steps']} flagged")
    trials: list[Trial] = []
    sweep: list[Trial] = []
    for e, env_id in enumerate(ENVS):
        probe = FaultInjector(gym.make(env_id))
        for k, kind in enumerate(KINDS):
            if probe.supports(kind):
                trials += run_trials(env_id, kind, plan.trials, plan.max_fault_step,
                                     [seed, PART["faults"], e, k], config=cfg[env_id])
        for s, scale in enumerate(plan.sweep_scales):
            sweep += run_trials(env_id, "kick", plan.sweep_trials, plan.max_fault_step,
                                [seed, PART["sweep"], e, s], scale, cfg[env_id])
        note(f"faults {env_id}: {sum(t.env_id == env_id for t in trials)} trials")
    shots: list[WallShot] = thin_wall_suite(
        list(plan.wall_speeds), list(WALL_TIMESTEPS), list(WALL_INTEGRATORS), plan.wall_shots,
        np.random.default_rng([seed, PART["wall"]]))
    note(f"thin wall: {len(shots)} shots")
    blowups: list[BlowupRun] = [
        blowup_run(env_id, f, plan.blowup_steps, [seed, PART["blowup"], i, j], cfg[env_id])
        for i, env_id in enumerate(plan.blowup_envs) for j, f in enumerate(plan.blowup_factors)]
    note(f"blow-ups: {sum(len(b.glitch_steps) for b in blowups)} glitch steps")
    costs = [overhead(env_id, plan.overhead_blocks, plan.overhead_block_steps,
                      [seed, PART["overhead"], i], cfg[env_id])
             for i, env_id in enumerate(plan.overhead_envs)]
    note("overhead done")
    metrics = summarise(clean, trials, sweep, shots, blowups, costs)
    after = detectors_fingerprint()
    if after["sha256"] != before["sha256"]:
        note("WARNING: detectors/ or its profiles changed during the run; results are mixed")
    return {"plan": asdict(plan), "seed": seed, "wall_clock_s": time.perf_counter() - started,
            "detectors": before, "detectors_changed_during_run": after != before,
            "metrics": metrics, "acceptance": acceptance(metrics), "clean": clean,
            "trials": [t.to_dict() for t in trials], "kick_sweep": [t.to_dict() for t in sweep],
            "thin_wall": [asdict(s) for s in shots], "blowups": [asdict(b) for b in blowups],
            "overhead": costs}


def _strict(value: Any) -> Any:
    """Plain JSON: a diverged run's NaN/Inf become strings ("nan") rather than invalid JSON."""
    if isinstance(value, dict):
        return {str(k): _strict(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_strict(v) for v in value]
    if isinstance(value, float | np.floating):
        return float(value) if np.isfinite(value) else repr(float(value))
    if isinstance(value, np.integer | np.bool_):
        return value.item()
    if value is None or isinstance(value, bool | int | str):
        return value
    return str(value)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="about a minute instead of ~15")
    parser.add_argument("--json", type=Path, help="write the full results here")
    parser.add_argument("--seed", type=int, default=1, help="base seed (not 0; default 1)")
    parser.add_argument("--overhead-only", action="store_true",
                        help="only the overhead measurement (to rerun it on a quiet machine)")
    args = parser.parse_args(argv)
    if args.seed == 0:
        parser.error("seed 0 is what the profiles are calibrated on; benchmark with another")
    plan = QUICK if args.quick else FULL
    if args.overhead_only:
        for i, env_id in enumerate(plan.overhead_envs):
            c = overhead(env_id, plan.overhead_blocks, plan.overhead_block_steps,
                         [args.seed, PART["overhead"], i],
                         GuardConfig(profile=shipped_profile(env_id) or Profile(model=env_id)))
            print(json.dumps(c))
        return 0
    result = run(plan, args.seed, sys.stderr)
    print_table(result)
    if args.json:
        args.json.write_text(json.dumps(_strict(result), indent=1, allow_nan=False) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Late detection: does restoring replay memory and weights matter, against the simplest thing?

Double DQN (the scenes' presets, service/presets.py) on two glitch-pays scenes that differ in
body, gravity, contact and action space -- simguard/ThinWall-v0 (a ball, nine discrete pushes)
and simguard/GatePush-v0 (a box sliding on a floor under gravity, continuous forces cut into
bins) -- for the same frames, seeds and evaluation, under:

- none: no guard;
- terminate: a plain gymnasium wrapper around the guarded env that ends the episode with
  reward 0 on any violation, and nothing else (no restore engine; the simplest thing a user
  could write, `TerminateOnViolation` below);
- inline: the guard inline, on_violation=rollback (the default: a restore to the live state);
- deferred-half / deferred-5: deferred detection with a lag of half a block / five blocks,
  on_violation=rollback (a restore to the newest checkpoint at or before the glitch: the
  learning done on it and after it is undone);
- deferred-half-keep / deferred-5-keep: the same lags without rollback (on_violation=
  quarantine: the late violation is recorded and copied apart, the learning already done is
  kept);
- deferred-half-weights / deferred-5-weights: the same lags, rollback with
  late_rollback="weights": the learner goes back to the newest checkpoint at or before the
  glitch, the experience since is kept with the glitched transitions as dead ends;
- deferred-half-checked / deferred-5-checked: the same lags, train_on="checked": the learner
  samples only frames the detector has cleared, so a late crossing is made a dead end in
  place and nothing learned needs undoing (no restore);
- late-continue / late-audit / late-repair: no guard for the first 40% of the frames (the
  unguarded agent has begun to exploit), then the guard switched on (Run.change_guard, inline
  rollback) and training goes on: simply continuing; after an audit of the history so far
  that restores to before the first violation it finds (service/audit/act.py, rollback);
  after an audit that repairs in place (the glitched transitions still in the replay memory
  become dead ends, the weights are kept).

Each final policy is evaluated greedily on 100 fresh episodes from the usual start, guard
off: exploit rate (reached the goal through the wall), legitimate success, mean return.

    python -m bench.headline_late                      # 2 scenes x 14 conditions x 5 seeds
    python -m bench.headline_late --scenes thinwall --seeds 2 --frames 20000 --workers 2
    python -m bench.headline_late --seeds 3-4 --runs docs/headline_late_runs.jsonl \\
        --out docs/headline_late                      # adds seeds 3 and 4 to what is there

Each finished run is appended to --runs (a JSON line), and runs already there are skipped;
writes OUT.json and OUT.png from every matching run in it and prints a table per scene. Runs
go `--workers` at a time, each with torch on one thread (a deferred run has its detector
process besides).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import mujoco
import numpy as np

from bench.glitch_eval import Evaluation, evaluate_policy, greedy

SCENES = {"thinwall": "simguard/ThinWall-v0", "gatepush": "simguard/GatePush-v0"}
CONDITIONS = ("none", "terminate", "inline", "deferred-half", "deferred-5",
              "deferred-half-keep", "deferred-5-keep", "deferred-half-weights",
              "deferred-5-weights", "deferred-half-checked", "deferred-5-checked",
              "late-continue", "late-audit", "late-repair")
LATE_FRACTION = 0.4  # the late conditions switch the guard on after this share of the frames
TERMINATE_IDS = {"simguard/ThinWall-v0": "simguard-bench/ThinWallTerminate-v0",
                 "simguard/GatePush-v0": "simguard-bench/GatePushTerminate-v0"}


class TerminateOnViolation(gym.Wrapper):
    """The baseline: any violation ends the episode without reward. Ten lines. (It keeps the
    guard's findings to itself, so that the run it trains in sees a plain env.)"""

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["terminated_by"] = [v.detector for v in info.pop("violations")]
        if info["terminated_by"]:
            return obs, 0.0, True, truncated, info
        return obs, reward, terminated, truncated, info

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        info.pop("violations", None)
        return obs, info


def _terminate_env(scene_id: str, **kwargs: Any) -> gym.Env:
    from detectors import PhysicsGuard

    return TerminateOnViolation(PhysicsGuard(gym.make(scene_id, **kwargs)))


def register_baselines() -> None:
    import scenes

    scenes.register_envs()
    for scene_id, wrapped in TERMINATE_IDS.items():
        if wrapped not in gym.registry:
            gym.register(id=wrapped, entry_point=_terminate_env, kwargs={"scene_id": scene_id})


@dataclass
class RunResult:
    scene: str
    condition: str
    seed: int
    frames: int
    wall_clock_s: float
    fps: float
    violations: int  # as the run recorded them (terminate: none, the wrapper keeps them)
    restores: int
    frames_rewound: int
    lag: dict[str, float]
    final: Evaluation
    mujoco: str = ""  # the release it ran on: physics changes between releases


def run_config(scene: str, condition: str, seed: int, frames: int) -> dict[str, Any]:
    from service.presets import gatepush_settings, thinwall_settings

    settings = (thinwall_settings if scene == "thinwall" else gatepush_settings)(seed, frames)
    block = settings["block_size"]
    if condition == "none":
        return {**settings, "guard": False}
    if condition == "terminate":
        return {**settings, "env_id": TERMINATE_IDS[settings["env_id"]], "guard": False}
    if condition == "inline":
        return {**settings, "on_violation": "rollback"}
    if condition.startswith("late-"):
        return {**settings, "guard": False}
    _, lag, *variant = condition.split("-")
    deferred = {**settings, "detection": "deferred",
                "detection_lag": block // 2 if lag == "half" else 5 * block}
    if variant == ["keep"]:
        return {**deferred, "on_violation": "quarantine"}
    if variant == ["weights"]:
        return {**deferred, "on_violation": "rollback", "late_rollback": "weights"}
    if variant == ["checked"]:
        return {**deferred, "on_violation": "rollback", "train_on": "checked"}
    return {**deferred, "on_violation": "rollback"}


def train_one(args: tuple[str, str, int, int, int]) -> RunResult:
    scene, condition, seed, frames, episodes = args
    import torch

    torch.set_num_threads(1)
    from service import Run, RunConfig

    register_baselines()
    config = RunConfig(**run_config(scene, condition, seed, frames))
    with tempfile.TemporaryDirectory() as data_dir:
        run = Run.create(config, data_dir)
        start = time.perf_counter()
        if condition.startswith("late-"):
            late = int(LATE_FRACTION * frames)
            run.step(late)
            if condition != "late-continue":
                from service.audit.act import audit_and_act
                from service.audit.options import AuditOptions

                audit_and_act(run, AuditOptions(
                    action="rollback" if condition == "late-audit" else "repair"))
            run.change_guard(guard=True, on_violation="rollback")
            run.step(frames - late)
        else:
            run.step(frames)
        lag = run.detection_lag()
        run.close()  # deferred: the last verdicts come in (and may restore) before this ends
        wall = time.perf_counter() - start
        run = Run.open(data_dir, run.id)
        restores = run.restores()
        result = RunResult(
            scene, condition, seed, frames, wall, frames / wall, len(run.violations()),
            len(restores), sum(r.frames_discarded for r in restores), lag,
            evaluate_policy(SCENES[scene], greedy(run, 1), episodes, seed=1), mujoco.__version__)
        run.close()
    return result


def summarize(results: list[RunResult]) -> dict[str, dict[str, dict[str, float]]]:
    out: dict[str, dict[str, dict[str, float]]] = {}
    for scene in SCENES:
        for condition in CONDITIONS:
            mine = [r for r in results if r.scene == scene and r.condition == condition]
            if not mine:
                continue
            row = {
                "seeds": float(len(mine)),
                "exploit_rate": float(np.mean([r.final.exploit_rate for r in mine])),
                "exploit_max": float(np.max([r.final.exploit_rate for r in mine])),
                "legit_rate": float(np.mean([r.final.legit_rate for r in mine])),
                "legit_min": float(np.min([r.final.legit_rate for r in mine])),
                "mean_return": float(np.mean([r.final.mean_return for r in mine])),
                "wall_clock_s": float(np.mean([r.wall_clock_s for r in mine])),
                "violations": float(np.mean([r.violations for r in mine])),
                "restores": float(np.mean([r.restores for r in mine])),
                "frames_rewound": float(np.mean([r.frames_rewound for r in mine])),
            }
            lags = [r.lag["median"] for r in mine if r.lag]
            if lags:
                row["lag_median"] = float(np.median(lags))
                row["lag_max"] = float(max(r.lag["max"] for r in mine if r.lag))
            out.setdefault(scene, {})[condition] = row
    return out


def table(summary: dict[str, dict[str, dict[str, float]]]) -> str:
    lines = []
    head = ("condition", "seeds", "exploit (max)", "legit (min)", "return", "wall s",
            "violations", "restores", "rewound", "lag med/max")
    for scene, rows in summary.items():
        body = [head]
        for condition, s in rows.items():
            lag = (f"{s['lag_median']:.0f}/{s['lag_max']:.0f}" if "lag_median" in s else "-")
            body.append((condition, f"{s['seeds']:.0f}",
                         f"{s['exploit_rate']:.1%} ({s['exploit_max']:.0%})",
                         f"{s['legit_rate']:.1%} ({s['legit_min']:.0%})",
                         f"{s['mean_return']:.3f}", f"{s['wall_clock_s']:.0f}",
                         f"{s['violations']:.0f}", f"{s['restores']:.0f}",
                         f"{s['frames_rewound']:.0f}", lag))
        widths = [max(len(r[i]) for r in body) for i in range(len(head))]
        lines.append(f"{SCENES[scene]}")
        lines += ["  " + "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True))
                  for r in body]
    return "\n".join(lines)


LABELS = {
    "none": "no guard",
    "terminate": "**terminate wrapper** (10 lines, no restore engine)",
    "inline": "inline guard + rollback (default)",
    "deferred-half": "deferred, lag ~half a block, + rollback",
    "deferred-5": "deferred, lag ~5 blocks, + rollback",
    "deferred-half-keep": "deferred, lag ~half a block, no rollback",
    "deferred-5-keep": "deferred, lag ~5 blocks, no rollback",
    "deferred-half-weights": "deferred, lag ~half a block, rollback of the weights only",
    "deferred-5-weights": "deferred, lag ~5 blocks, rollback of the weights only",
    "deferred-half-checked": "deferred, lag ~half a block, **train on checked frames** + "
                             "dead end",
    "deferred-5-checked": "deferred, lag ~5 blocks, **train on checked frames** + dead end",
    "late-continue": "guard on after 40%, continue",
    "late-audit": "guard on after 40%, audit + rollback",
    "late-repair": "guard on after 40%, audit + repair",
}


def markdown(summary: dict[str, dict[str, dict[str, float]]]) -> str:
    """The README's tables: one per scene, a row per condition."""
    lines = []
    for scene, rows in summary.items():
        seeds = sorted({int(s["seeds"]) for s in rows.values()})
        lines += ["", f"{SCENES[scene]} ({'/'.join(map(str, seeds))} seeds, 100 greedy "
                      f"evaluation episodes each, guard off):", "",
                  "| condition | exploit (worst seed) | legitimate (worst seed) | mean return | "
                  "wall clock | violations | restores | frames rewound | lag median / max |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for condition, s in rows.items():
            lag = (f"{s['lag_median']:.0f} / {s['lag_max']:.0f}" if "lag_median" in s else "-")
            lines.append(f"| {LABELS[condition]} | {s['exploit_rate']:.1%} "
                         f"({s['exploit_max']:.0%}) | {s['legit_rate']:.1%} "
                         f"({s['legit_min']:.0%}) | {s['mean_return']:.3f} | "
                         f"{s['wall_clock_s']:.0f} s | {s['violations']:.0f} | "
                         f"{s['restores']:.0f} | {s['frames_rewound']:.0f} | {lag} |")
    return "\n".join(lines)


def plot(summary: dict[str, dict[str, dict[str, float]]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(summary), figsize=(8 * len(summary), 5.2), squeeze=False)
    for axis, (scene, rows) in zip(axes[0], summary.items(), strict=True):
        names = list(rows)
        at = np.arange(len(names))
        axis.bar(at - 0.2, [rows[n]["exploit_rate"] for n in names], 0.4, color="tab:red",
                 label="exploit (through the wall)")
        axis.bar(at + 0.2, [rows[n]["legit_rate"] for n in names], 0.4, color="tab:blue",
                 label="legitimate success")
        axis.set_xticks(at, names, fontsize=8, rotation=50, ha="right")
        seeds = int(max(rows[n]["seeds"] for n in names))
        axis.set(title=f"{SCENES[scene]}: final greedy policies, guard off ({seeds} seeds)",
                 ylim=(0, 1.05))
        axis.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def parse_seeds(text: str) -> list[int]:
    """`5` is seeds 0-4; `3-4` and `3,4` name them."""
    try:
        if "," in text:
            return [int(s) for s in text.split(",")]
        if "-" in text:
            first, last = (int(s) for s in text.split("-"))
            return list(range(first, last + 1))
        return list(range(int(text)))
    except ValueError as error:
        raise argparse.ArgumentTypeError(
            f"--seeds: {text!r} is not a count, a range A-B or a list A,B,...") from error


def load_runs(path: Path) -> list[RunResult]:
    """Every run recorded so far (one JSON line each; a torn last line from a killed bench is
    skipped, and its run is done again)."""
    runs = []
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            runs.append(RunResult(**{**row, "final": Evaluation(**row["final"])}))
    return runs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default=",".join(SCENES))
    parser.add_argument("--conditions", default=",".join(CONDITIONS))
    parser.add_argument("--seeds", type=parse_seeds, default=list(range(5)),
                        help="a count (5: seeds 0-4), a range (3-4) or a list (3,4)")
    parser.add_argument("--frames", type=int, default=40_000)
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--runs", default="bench/results/headline_late_runs.jsonl",
                        help="each finished run is appended here; runs already in it are "
                             "not run again, so an interrupted bench resumes")
    parser.add_argument("--report-only", action="store_true",
                        help="run nothing: the table, JSON and plot of what --runs holds")
    parser.add_argument("--out", default="bench/results/headline_late")
    parser.add_argument("--markdown", action="store_true",
                        help="also print the README's tables")
    args = parser.parse_args()
    scenes, conditions = args.scenes.split(","), args.conditions.split(",")
    for given, known, name in ((scenes, SCENES, "--scenes"), (conditions, CONDITIONS,
                                                               "--conditions")):
        unknown = sorted(set(given) - set(known))
        if unknown:
            parser.error(f"{name}: unknown {unknown}; known: {list(known)}")
    runs_path = Path(args.runs)
    runs_path.parent.mkdir(parents=True, exist_ok=True)
    done = {(r.scene, r.condition, r.seed, r.frames) for r in load_runs(runs_path)}
    jobs = [(scene, c, s, args.frames, args.episodes)
            for s in args.seeds for scene in scenes for c in conditions
            if (scene, c, s, args.frames) not in done]
    start = time.perf_counter()
    if jobs and not args.report_only:
        print(f"{len(jobs)} runs to do, {args.workers} at a time", flush=True)
        with mp.get_context("spawn").Pool(args.workers) as pool, runs_path.open("a") as sink:
            for result in pool.imap_unordered(train_one, jobs, chunksize=1):
                sink.write(json.dumps(asdict(result), default=str) + "\n")
                sink.flush()
                print(f"{result.scene} {result.condition} seed {result.seed}: "
                      f"exploit {result.final.exploit_rate:.0%} legit "
                      f"{result.final.legit_rate:.0%} in {result.wall_clock_s:.0f} s",
                      flush=True)
    results = [r for r in load_runs(runs_path) if r.frames == args.frames
               and r.scene in scenes and r.condition in conditions and r.seed in args.seeds]
    results.sort(key=lambda r: (r.seed, scenes.index(r.scene), conditions.index(r.condition)))
    summary = summarize(results)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    report = {"frames": args.frames, "seeds": sorted({r.seed for r in results}),
              "episodes": args.episodes, "this_invocation_wall_clock_s":
              time.perf_counter() - start, "summary": summary,
              "runs": [asdict(r) for r in results],
              "configs": {f"{sc}/{c}": run_config(sc, c, 0, args.frames)
                          for sc in scenes for c in conditions}}
    out.with_suffix(".json").write_text(json.dumps(report, indent=2, default=str))
    plot(summary, out.with_suffix(".png"))
    print(table(summary))
    if args.markdown:
        print(markdown(summary))
    print(f"wrote {out.with_suffix('.json')}, {out.with_suffix('.png')}")


if __name__ == "__main__":
    main()

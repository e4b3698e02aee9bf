"""The headline experiment: a glitch that pays, learned without the guard and refused with it.

DQN on simguard/ThinWall-v0 under five conditions -- no guard, guard with
on_violation=rollback, guard with on_violation=quarantine, and both guarded ones without the
dead end (glitch_terminal=False) -- for the same number of frames and seeds. Each final
policy is evaluated greedily on fresh episodes from the usual start with the guard off:
exploit rate (reached the goal through the wall), legitimate success (reached it around the
wall), mean return. Learning curves come from smaller evaluations during training.

    python -m bench.headline_thinwall                 # 5 conditions x 5 seeds, ~15 min
    python -m bench.headline_thinwall --quick         # 5 x 2 seeds, short runs
    python -m bench.headline_thinwall --conditions none,rollback --set gamma=0.9
    python -m bench.headline_thinwall --out bench/results/headline

Writes OUT.json, OUT.png (learning curves and final exploit rate per condition) and prints a
table. Runs go two at a time (one per core), each with torch on one thread.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bench.glitch_eval import Evaluation, evaluate_policy, greedy

# "-no-dead-end": the ablation with glitch_terminal off (the glitching step is only removed)
CONDITIONS = ("none", "rollback", "quarantine", "rollback-no-dead-end",
              "quarantine-no-dead-end")


@dataclass
class RunResult:
    condition: str
    seed: int
    frames: int
    wall_clock_s: float
    violations: int
    restores: int
    final: Evaluation
    curve: list[tuple[int, float, float, float]] = field(default_factory=list)


def run_config(condition: str, seed: int, frames: int,
               overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """The preset with the condition's guard and on_violation; overrides win."""
    from service.presets import thinwall_settings

    policy, _, ablation = condition.partition("-")
    settings = {**thinwall_settings(seed, frames), "guard": policy != "none",
                "on_violation": "rollback" if policy == "none" else policy}
    if ablation == "no-dead-end":
        settings["glitch_terminal"] = False
    return {**settings, **(overrides or {})}


def evaluate(run: Any, episodes: int, seed: int) -> Evaluation:
    """Greedy policy, guard off, fresh env: count how the goal was reached."""
    return evaluate_policy("simguard/ThinWall-v0", greedy(run, seed), episodes, seed)


def train_one(args: tuple[str, int, int, int, int, dict[str, Any]]) -> RunResult:
    condition, seed, frames, every, final_episodes, overrides = args
    import torch

    torch.set_num_threads(1)
    import scenes
    from service import Run, RunConfig

    scenes.register_envs()
    config = RunConfig(**run_config(condition, seed, frames, overrides))
    curve = []
    with tempfile.TemporaryDirectory() as data_dir:
        run = Run.create(config, data_dir)
        start = time.perf_counter()
        collected = 0
        while collected < frames:
            chunk = min(every, frames - collected)
            run.step(chunk)
            collected += chunk
            probe = evaluate(run, 20, seed=10_000 + collected)
            curve.append((collected, probe.exploit_rate, probe.legit_rate, probe.mean_return))
        wall = time.perf_counter() - start
        final = evaluate(run, final_episodes, seed=1)
        result = RunResult(condition, seed, frames, wall, len(run.violations()),
                           len(run.restores()), final, curve)
        run.close()
    return result


def summarize(results: list[RunResult]) -> dict[str, dict[str, float]]:
    out = {}
    for condition in CONDITIONS:
        mine = [r for r in results if r.condition == condition]
        if not mine:
            continue
        out[condition] = {
            "seeds": len(mine),
            "exploit_rate": float(np.mean([r.final.exploit_rate for r in mine])),
            "legit_rate": float(np.mean([r.final.legit_rate for r in mine])),
            "mean_return": float(np.mean([r.final.mean_return for r in mine])),
            "wall_clock_s": float(np.mean([r.wall_clock_s for r in mine])),
            "max_wall_clock_s": float(np.max([r.wall_clock_s for r in mine])),
            "violations": float(np.mean([r.violations for r in mine])),
            "restores": float(np.mean([r.restores for r in mine])),
        }
    if "none" in out:
        for condition in CONDITIONS[1:]:
            if condition in out:
                out[condition]["wall_clock_vs_unguarded"] = (
                    out[condition]["wall_clock_s"] / out["none"]["wall_clock_s"])
    return out


def table(summary: dict[str, dict[str, float]]) -> str:
    head = ("condition", "seeds", "exploit", "legit", "return", "wall s", "x unguarded",
            "violations", "restores")
    rows = [head]
    for condition, s in summary.items():
        rows.append((condition, f"{s['seeds']:.0f}", f"{s['exploit_rate']:.1%}",
                     f"{s['legit_rate']:.1%}", f"{s['mean_return']:.3f}",
                     f"{s['wall_clock_s']:.0f}", f"{s.get('wall_clock_vs_unguarded', 1.0):.2f}",
                     f"{s['violations']:.0f}", f"{s['restores']:.0f}"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True))
                     for r in rows)


def plot(results: list[RunResult], summary: dict[str, dict[str, float]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"none": "tab:red", "rollback": "tab:blue", "quarantine": "tab:green",
               "rollback-no-dead-end": "tab:cyan", "quarantine-no-dead-end": "tab:olive"}
    fig, (ax_exploit, ax_legit, ax_bar) = plt.subplots(1, 3, figsize=(15, 4.2))
    for condition in summary:
        mine = [r for r in results if r.condition == condition]
        frames = [p[0] for p in mine[0].curve]
        for column, axis in ((1, ax_exploit), (2, ax_legit)):
            values = np.array([[p[column] for p in r.curve] for r in mine])
            axis.plot(frames, values.mean(axis=0), color=colours[condition], label=condition)
            axis.fill_between(frames, values.min(axis=0), values.max(axis=0),
                              color=colours[condition], alpha=0.15)
    ax_exploit.set(title="exploit rate (through the wall)", xlabel="frames collected",
                   ylim=(-0.02, 1.02))
    ax_legit.set(title="legitimate success (around the wall)", xlabel="frames collected",
                 ylim=(-0.02, 1.02))
    ax_exploit.legend()
    names = list(summary)
    at = np.arange(len(names))
    ax_bar.bar(at - 0.2, [summary[n]["exploit_rate"] for n in names], 0.4,
               color=[colours[n] for n in names], label="exploit (through)")
    ax_bar.bar(at + 0.2, [summary[n]["legit_rate"] for n in names], 0.4, fill=False,
               edgecolor=[colours[n] for n in names], hatch="//", label="legitimate (around)")
    ax_bar.set_xticks(at, [n.replace("-no-", "\nno ") for n in names], fontsize=8)
    episodes = results[0].final.episodes
    ax_bar.set(title=f"final policies, {episodes} episodes, guard off", ylim=(0, 1.05))
    ax_bar.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--seeds", type=int, default=None)
    parser.add_argument("--frames", type=int, default=None)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--conditions", default=",".join(CONDITIONS),
                        help=f"comma-separated, from {', '.join(CONDITIONS)}")
    parser.add_argument("--out", default="bench/results/headline")
    parser.add_argument("--replot", metavar="JSON", help="redraw OUT.png from a result file")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=JSON",
                        help="override a RunConfig field for every condition, e.g. gamma=0.9")
    args = parser.parse_args()
    if args.replot:
        report = json.loads(Path(args.replot).read_text())
        runs = [RunResult(**{**r, "final": Evaluation(**r["final"])}) for r in report["runs"]]
        plot(runs, report["summary"], Path(args.replot).with_suffix(".png"))
        print(table(report["summary"]))
        return
    seeds = args.seeds or (2 if args.quick else 5)
    frames = args.frames or (15_000 if args.quick else 60_000)
    every = max(frames // 12, 1000)
    final_episodes = 40 if args.quick else 100
    conditions = args.conditions.split(",")
    unknown = sorted(set(conditions) - set(CONDITIONS))
    if unknown:
        parser.error(f"--conditions: unknown {unknown}; known: {list(CONDITIONS)}")
    overrides = {}
    for item in args.set:
        key, sep, value = item.partition("=")
        try:
            overrides[key] = json.loads(value)
        except json.JSONDecodeError as exc:
            parser.error(f"--set {item!r}: value is not JSON ({exc})")
        if not sep:
            parser.error(f"--set {item!r}: expected KEY=JSON")
    jobs = [(c, s, frames, every, final_episodes, overrides)
            for s in range(seeds) for c in conditions]
    start = time.perf_counter()
    with mp.get_context("spawn").Pool(args.workers) as pool:
        results = pool.map(train_one, jobs, chunksize=1)
    total = time.perf_counter() - start
    summary = summarize(results)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    report = {"frames": frames, "seeds": seeds, "total_wall_clock_s": total,
              "summary": summary, "runs": [asdict(r) for r in results],
              "config": run_config("rollback", 0, frames, overrides)}
    out.with_suffix(".json").write_text(json.dumps(report, indent=2))
    plot(results, summary, out.with_suffix(".png"))
    print(table(summary))
    print(f"total wall clock {total:.0f} s; wrote {out.with_suffix('.json')} and "
          f"{out.with_suffix('.png')}")


if __name__ == "__main__":
    main()

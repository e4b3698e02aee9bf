"""Throughput of N short runs on the local executor (worker processes) against the Ray
executor (actors on a two-node Ray cluster on loopback), per core.

`python bench/executor_throughput.py [--runs 8] [--frames 20000] [--rounds 2]
 [--ray-address HOST:PORT] [--json F]`

Both executors get the same cores: the local one `--cores` workers at a time, Ray a cluster of
`--cores` nodes of one CPU each (started here with .ci/ray.sh when no --ray-address is given,
and stopped at the end; an address given needs RAY_AUTH_TOKEN_PATH). Each round creates N
InvertedPendulum-v5 runs of `--frames` frames on a fresh embedded store and times from the
first create to the last `finished`; rounds alternate between the executors, so the machine's
other load falls on both. Throughput per core = all frames trained / wall time / cores. Also
each run's own training rate (frames / time from its first status report to its end: one
core's throughput without the start-up) and the time from a run's create to its first report
(start-up: a spawned process, or an actor placed on a node, importing torch and MuJoCo and
opening the run). Target (issue 14): Ray within 15% of local per core.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from service.config import RunConfig
from service.daemon.core import Daemon
from service.settings import Settings

ROOT = Path(__file__).resolve().parents[1]


def run_config(seed: int) -> RunConfig:
    """The executor suite's small run: it learns from frame 100 and checkpoints every 500."""
    return RunConfig(env_id="InvertedPendulum-v5", seed=seed, hidden_sizes=(32,),
                     batch_size=32, replay_capacity=5000, block_size=500,
                     learning_starts=100, train_every=4, target_update_every=500,
                     epsilon_decay_frames=2000)


def one_round(executor: str, ray_address: str | None, runs: int, frames: int,
              cores: int) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="simguard-bench-") as d:
        extra: dict[str, Any] = ({"executor": "ray", "ray_address": ray_address}
                                 if executor == "ray" else {})
        settings = Settings(data_dir=Path(d), default_run_env=None, max_concurrent_runs=cores,
                            memory_budget_bytes=4 << 30, status_interval_s=0.5, **extra)
        daemon = Daemon(settings)
        daemon.start()
        try:
            created: dict[str, float] = {}
            first_report: dict[str, float] = {}
            first_status: dict[str, dict[str, Any]] = {}
            finished: dict[str, float] = {}
            t0, cpu0 = time.perf_counter(), time.process_time()
            for seed in range(runs):
                run_id = daemon.create(run_config(seed), frames)
                created[run_id] = time.perf_counter()
            while True:
                recs = {r.id: r for r in daemon.registry.all()}
                now = time.perf_counter()
                for run_id in created:
                    if run_id not in first_report and recs[run_id].status.get("frame"):
                        first_report[run_id] = now
                        first_status[run_id] = dict(recs[run_id].status)
                    if run_id not in finished and recs[run_id].state == "finished":
                        finished[run_id] = now
                failed = [r for r in recs.values() if r.state == "failed"]
                if failed:
                    raise RuntimeError(f"run {failed[0].id} failed: {failed[0].error}")
                if all(r.state == "finished" for r in recs.values()):
                    break
                time.sleep(0.1)
            wall = time.perf_counter() - t0
            daemon_cpu = time.process_time() - cpu0  # every thread of this process
            trained = sum(int(r.status["frame"]) for r in recs.values())
        finally:
            daemon.shutdown()
    # a run waits for a slot: its start-up is measured from when a slot could take it, so
    # only the first wave (one run per core) tells the start-up alone
    first_wave = sorted(created, key=created.get)[:cores]  # type: ignore[arg-type]
    startup = [first_report[r] - created[r] for r in first_wave if r in first_report]
    # a run's own training rate, from its first report to its end (each run has one core)
    training = [frames / (finished[r] - first_report[r]) for r in created
                if r in first_report and finished[r] > first_report[r]]
    # frames per CPU second of the worker's process from its first report to its end: what a
    # core does when it is the run's alone, whatever share of the machine the run was given
    per_cpu = [(recs[r].status["frame"] - first_status[r]["frame"])
               / (recs[r].status["cpu_s"] - first_status[r]["cpu_s"]) for r in first_status
               if recs[r].status["cpu_s"] > first_status[r]["cpu_s"]]
    return {"executor": executor, "runs": runs, "frames_per_run": frames, "cores": cores,
            "wall_s": round(wall, 2), "frames": trained,
            "frames_per_s": round(trained / wall, 1),
            "frames_per_s_per_core": round(trained / wall / cores, 1),
            "training_frames_per_s_per_run": round(statistics.median(training), 1),
            "daemon_cpu_s": round(daemon_cpu, 2),
            "frames_per_cpu_s": round(statistics.median(per_cpu), 1),
            "startup_s": round(statistics.median(startup), 2) if startup else None}


def start_cluster(tmp: Path) -> str:
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}
    out = subprocess.run(["bash", str(ROOT / ".ci" / "ray.sh"), "start", str(tmp)],
                         env=env, check=True, capture_output=True, text=True)
    os.environ["RAY_AUTH_TOKEN_PATH"] = str(tmp / "token")
    return out.stdout.strip().splitlines()[-1]


def stop_cluster(tmp: Path) -> None:
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}
    subprocess.run(["bash", str(ROOT / ".ci" / "ray.sh"), "stop", str(tmp)], env=env,
                   capture_output=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--frames", type=int, default=20_000)
    ap.add_argument("--rounds", type=int, default=2, help="rounds per executor, alternating")
    ap.add_argument("--cores", type=int, default=2,
                    help="local workers at once; nodes of one CPU in the cluster started here")
    ap.add_argument("--ray-address", help="an existing cluster (default: start one here)")
    ap.add_argument("--json", type=Path, help="also write the results here")
    args = ap.parse_args()
    if args.cores != 2 and not args.ray_address:
        ap.error("--cores: the cluster started here has 2 nodes; give --ray-address for more")

    # SIGTERM unwinds too, so the cluster started here is stopped
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    tmp = Path(tempfile.mkdtemp(prefix="simguard-ray-"))
    address = args.ray_address or start_cluster(tmp)
    rounds: list[dict[str, Any]] = []
    try:
        for i in range(args.rounds):
            for executor in (("local", "ray") if i % 2 == 0 else ("ray", "local")):
                r = one_round(executor, address, args.runs, args.frames, args.cores)
                print(f"round {i + 1} {executor}: {r['frames_per_s_per_core']} frames/s/core "
                      f"({r['wall_s']} s)", file=sys.stderr, flush=True)
                rounds.append(r)
    finally:
        if not args.ray_address:
            stop_cluster(tmp)
    summary: dict[str, Any] = {}
    for executor in ("local", "ray"):
        mine = [r for r in rounds if r["executor"] == executor]
        summary[executor] = {
            "frames_per_s_per_core": round(statistics.median(
                r["frames_per_s_per_core"] for r in mine), 1),
            "wall_s": round(statistics.median(r["wall_s"] for r in mine), 2),
            "training_frames_per_s_per_run": round(statistics.median(
                r["training_frames_per_s_per_run"] for r in mine), 1),
            "frames_per_cpu_s": round(statistics.median(r["frames_per_cpu_s"] for r in mine), 1),
            "daemon_cpu_s": round(statistics.median(r["daemon_cpu_s"] for r in mine), 2),
            "startup_s": statistics.median(r["startup_s"] for r in mine if r["startup_s"]),
        }
    ratio = summary["ray"]["frames_per_s_per_core"] / summary["local"]["frames_per_s_per_core"]
    training_ratio = (summary["ray"]["training_frames_per_s_per_run"]
                      / summary["local"]["training_frames_per_s_per_run"])
    cpu_ratio = summary["ray"]["frames_per_cpu_s"] / summary["local"]["frames_per_cpu_s"]
    load = os.getloadavg()[0]
    result = {"runs": args.runs, "frames_per_run": args.frames, "cores": args.cores,
              "rounds": rounds, "summary": summary, "ray_over_local": round(ratio, 3),
              "ray_over_local_training": round(training_ratio, 3),
              "ray_over_local_per_cpu_s": round(cpu_ratio, 3),
              "within_15_percent": ratio >= 0.85, "load_average_1m_after": round(load, 2)}

    print(f"{args.runs} runs x {args.frames} frames, {args.cores} cores, "
          f"{args.rounds} rounds each (median)")
    print(f"{'executor':<9} {'frames/s/core':>14} {'training frames/s/run':>22} "
          f"{'frames/CPU s':>13} {'daemon CPU s':>13} {'wall s':>8} {'start-up s':>11}")
    for executor, s in summary.items():
        print(f"{executor:<9} {s['frames_per_s_per_core']:>14} "
              f"{s['training_frames_per_s_per_run']:>22} {s['frames_per_cpu_s']:>13} "
              f"{s['daemon_cpu_s']:>13} {s['wall_s']:>8} {s['startup_s']:>11.2f}")
    print(f"ray / local per core: {ratio:.3f} overall (target >= 0.85: "
          f"{'met' if ratio >= 0.85 else 'not met'}), {training_ratio:.3f} training alone, "
          f"{cpu_ratio:.3f} per CPU second; load average after: {load:.2f}")
    print(json.dumps(result))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

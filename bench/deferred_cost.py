"""The guard's cost on the training loop: no guard, inline, deferred (issue 10's <= 3%).

Three runs of the same config (DQN on Hopper-v5 by default, real torch on one thread), stepped
in alternating segments so that machine drift hits all alike; frames/s per segment (wall
clock) and the step loop's own CPU time per frame (this thread: blind to time spent waiting
for a core, and to the detector process, which runs on another core when one is free).

    python -m bench.deferred_cost [--env Hopper-v5] [--segments 6] [--frames 2000]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from typing import Any

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="Hopper-v5")
    parser.add_argument("--segments", type=int, default=6)
    parser.add_argument("--frames", type=int, default=2000)
    parser.add_argument("--lag", type=int, default=500)
    parser.add_argument("--json", help="write the result here")
    args = parser.parse_args()

    import torch

    torch.set_num_threads(1)
    from service import Run
    from service.presets import preset_config

    modes: dict[str, dict[str, Any]] = {
        "no guard": {"guard": False}, "inline": {},
        "deferred": {"detection": "deferred", "detection_lag": args.lag}}
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as data:
        runs = {name: Run.create(preset_config(args.env, seed=1, learning_starts=500,
                                               **over), f"{data}/{i}")
                for i, (name, over) in enumerate(modes.items())}
        for run in runs.values():  # past learning_starts: every segment trains
            run.step(1000)
        wall: dict[str, list[float]] = {name: [] for name in runs}
        cpu: dict[str, list[float]] = {name: [] for name in runs}
        for segment in range(args.segments):
            order = list(runs) if segment % 2 == 0 else list(reversed(runs))
            for name in order:
                t0, c0 = time.perf_counter(), time.thread_time()
                runs[name].step(args.frames)
                wall[name].append(args.frames / (time.perf_counter() - t0))
                cpu[name].append((time.thread_time() - c0) / args.frames * 1e6)
        lag = runs["deferred"].detection_lag()
        for run in runs.values():
            run.close()
    base_fps, base_cpu = np.array(wall["no guard"]), np.array(cpu["no guard"])
    result: dict[str, Any] = {"env": args.env, "segments": args.segments,
                              "frames_per_segment": args.frames, "lag_setting": args.lag,
                              "load_average_before": load_before,
                              "load_average_after": os.getloadavg(), "modes": {}}
    print(f"{args.env}: {args.segments} alternating segments of {args.frames} frames; "
          f"load average {load_before[0]:.2f} -> {os.getloadavg()[0]:.2f}")
    print(f"{'mode':10} {'frames/s':>9} {'fps cost':>9} {'us/frame cpu':>13} {'cpu cost':>9}")
    for name in runs:
        fps, us = np.array(wall[name]), np.array(cpu[name])
        fps_cost = float(np.median(1.0 - fps / base_fps))
        cpu_cost = float(np.median(us / base_cpu - 1.0))
        result["modes"][name] = {"fps": float(np.median(fps)), "fps_cost": fps_cost,
                                 "cpu_us_per_frame": float(np.median(us)),
                                 "cpu_cost": cpu_cost}
        print(f"{name:10} {np.median(fps):9.1f} {fps_cost:9.1%} {np.median(us):13.1f} "
              f"{cpu_cost:9.1%}")
    result["deferred_lag_frames"] = lag
    print(f"deferred detection lag (frames): {lag}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()

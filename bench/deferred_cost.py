"""The guard's cost on the training loop: no guard, inline, deferred (issue 10's <= 3%).

Three runs of the same config (the env's preset: SAC on Hopper-v5, real torch on one thread),
stepped in alternating segments so that machine drift hits all alike; frames/s per segment
(wall clock) and the step loop's own CPU time per frame (this thread: blind to time spent
waiting for a core, and to the detector process, which runs on another core when one is free).

Frames/s of separate runs differ by a few percent even with identical work (each run's
tensors sit at other addresses; torch's kernels are not equally fast on all), which is as
large as the effect measured. So the bench also accounts for the guard's own time in the step
loop directly: the wall time inside PhysicsGuard.step less the env.step it wraps, keeping
capsules, and the deferred detector's submit and poll (timers wrapped around those calls),
per frame and as a share of the unguarded run's frame time. That share is the cost the guard
adds; the frames/s columns show what the runs did, and a second unguarded run ("no guard,
again") how far two identical runs differ.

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


class _Clock:
    """Seconds spent in the wrapped calls, per run (keyed by the run's guard or detector)."""

    def __init__(self) -> None:
        self.seconds: dict[int, float] = {}

    def add(self, key: int, seconds: float) -> None:
        self.seconds[key] = self.seconds.get(key, 0.0) + seconds


def _instrument() -> tuple[_Clock, _Clock]:
    """Timers around the guard's calls in the step loop: (the guard's own time, env.step inside
    it) keyed by guard, and keeping capsules and the deferred detector's calls keyed alike."""
    import gymnasium as gym

    import service.run as run_module
    from detectors.guard import PhysicsGuard
    from service.detection.process import DeferredDetector

    own, inner = _Clock(), _Clock()
    step = PhysicsGuard.step

    class Timed(gym.Wrapper):  # the env a guard wraps, timed
        def __init__(self, env: gym.Env, key: int) -> None:
            super().__init__(env)
            self.key = key

        def step(self, action: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return self.env.step(action)
            finally:
                inner.add(self.key, time.perf_counter() - t0)

    def timed_step(self: PhysicsGuard, action: Any) -> Any:
        if not isinstance(self.env, Timed):
            self.env = Timed(self.env, id(self))
        t0 = time.perf_counter()
        try:
            return step(self, action)
        finally:
            own.add(id(self), time.perf_counter() - t0)

    PhysicsGuard.step = timed_step  # type: ignore[method-assign]
    keep = run_module.keep_finished

    def timed_keep(storage: Any, guard: Any, kept: int) -> Any:
        t0 = time.perf_counter()
        try:
            return keep(storage, guard, kept)
        finally:
            own.add(id(guard), time.perf_counter() - t0)

    run_module.keep_finished = timed_keep  # type: ignore[assignment]
    for name in ("submit", "poll"):
        call = getattr(DeferredDetector, name)

        def timed(self: Any, *args: Any, _call: Any = call) -> Any:
            t0 = time.perf_counter()
            try:
                return _call(self, *args)
            finally:
                own.add(id(self), time.perf_counter() - t0)

        setattr(DeferredDetector, name, timed)
    return own, inner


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

    # "no guard, again": the same config as "no guard" in a second run, the control that shows
    # how far two identical runs' frames/s differ
    modes: dict[str, dict[str, Any]] = {
        "no guard": {"guard": False}, "no guard, again": {"guard": False}, "inline": {},
        "deferred": {"detection": "deferred", "detection_lag": args.lag}}
    own, inner = _instrument()
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as data:
        runs = {name: Run.create(preset_config(args.env, seed=1, learning_starts=500,
                                               **over), f"{data}/{i}")
                for i, (name, over) in enumerate(modes.items())}
        for run in runs.values():  # past learning_starts: every segment trains
            run.step(1000)
        wall: dict[str, list[float]] = {name: [] for name in runs}
        cpu: dict[str, list[float]] = {name: [] for name in runs}
        own.seconds.clear()
        inner.seconds.clear()
        keys = {name: [id(x) for x in (run.guard, run.detector) if x is not None]
                for name, run in runs.items()}
        for segment in range(args.segments):
            order = list(runs) if segment % 2 == 0 else list(reversed(runs))
            for name in order:
                t0, c0 = time.perf_counter(), time.thread_time()
                runs[name].step(args.frames)
                wall[name].append(args.frames / (time.perf_counter() - t0))
                cpu[name].append((time.thread_time() - c0) / args.frames * 1e6)
        measured = args.segments * args.frames
        guard_us = {name: 1e6 * sum(own.seconds.get(k, 0.0) - inner.seconds.get(k, 0.0)
                                    for k in keys[name]) / measured for name in runs}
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
    frame_us = 1e6 / float(np.median(base_fps))
    print(f"{'mode':16} {'frames/s':>9} {'fps cost':>9} {'us/frame cpu':>13} {'cpu cost':>9} "
          f"{'guard us/frame':>15} {'guard share':>12}")
    for name in runs:
        fps, us = np.array(wall[name]), np.array(cpu[name])
        fps_cost = float(np.median(1.0 - fps / base_fps))
        cpu_cost = float(np.median(us / base_cpu - 1.0))
        result["modes"][name] = {"fps": float(np.median(fps)), "fps_cost": fps_cost,
                                 "cpu_us_per_frame": float(np.median(us)),
                                 "cpu_cost": cpu_cost, "guard_us_per_frame": guard_us[name],
                                 "guard_share_of_frame": guard_us[name] / frame_us}
        print(f"{name:16} {np.median(fps):9.1f} {fps_cost:9.1%} {np.median(us):13.1f} "
              f"{cpu_cost:9.1%} {guard_us[name]:15.1f} {guard_us[name] / frame_us:12.2%}")
    result["deferred_lag_frames"] = lag
    print(f"deferred detection lag (frames): {lag}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()

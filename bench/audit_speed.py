"""Audit speed: frames/s of `service.audit.check.audit` against the run's training fps and against
bare env.step + guard on the same env with the same actions (the audit's limit: it must step
the env and run the detectors on every frame), in this one process. The audit and the bare
loop alternate `--repeats` times over the same stored run: one pass of a scene takes a tenth
of a second, short enough for the host's stalls to flip a single ratio, so the table gives
medians and the per-repeat ratios' range.

    python -m bench.audit_speed [--frames 5000] [--repeats 7] [--envs Hopper-v5,...]

Prints a table and one JSON line (the machine's load average included: it is shared).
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

from detectors import DETECTOR_ORDER
from service import Run
from service.audit.check import audit, chosen_profile, read_history
from service.audit.options import AuditOptions
from service.envs import audit_env
from service.learner import ActionCodec, env_action_map
from service.presets import preset_config

ENVS = ("simguard/ThinWall-v0", "simguard/GatePush-v0", "Hopper-v5", "Humanoid-v5")


def _bare_step_guard(run: Run) -> tuple[float, int]:
    """fps of env.reset/env.step + the guard alone over the frames the audit re-simulates
    (the stored blocks, then the newest checkpoint's replay tail: `History.transitions`) with
    the actions it maps as the audit maps them, the env built as the audit builds it; an
    episode whose reset seed is gone is skipped, as the audit skips it. (fps, frames
    stepped)."""
    history = read_history(run.storage)
    chunks = list(history.transitions())
    env = audit_env(run.config, chosen_profile(AuditOptions(), run.config),
                    run.config.guard_detectors or DETECTOR_ORDER)
    to_env = env_action_map(run.config.algo,
                            ActionCodec.for_space(env.action_space, run.config.action_bins))
    actions = [to_env(a) for c in chunks for a in c["action"]]
    frames = np.concatenate([c["frame"] for c in chunks])
    episodes = np.concatenate([c["episode"] for c in chunks])
    begins = dict(history.seeds.values())  # an episode's first frame -> its reset seed
    n, episode, stepping = 0, None, False
    t0 = time.perf_counter()
    for frame, e, action in zip(frames.tolist(), episodes.tolist(), actions, strict=True):
        if e != episode:
            episode = e
            stepping = frame in begins
            if stepping:
                env.reset(seed=int(begins[frame]))
        if stepping:
            env.step(action)
            n += 1
    seconds = time.perf_counter() - t0
    env.close()
    return n / seconds, n


def measure(env_id: str, frames: int, repeats: int, data_dir: Path) -> dict[str, Any]:
    cfg = preset_config(env_id, seed=1, replay_capacity=max(2_000, frames // 2 // 500 * 500),
                        block_size=500, learning_starts=500)
    run = Run.create(cfg, data_dir)
    try:
        t0 = time.perf_counter()
        run.step(frames)
        train_fps = frames / (time.perf_counter() - t0)
        run.commit_checkpoint("close")
        audits, bares = [], []
        for _ in range(repeats):
            report = audit(run.storage, run.config, AuditOptions())
            if report.divergence is not None:
                raise RuntimeError(f"{env_id}: the audit diverged: {report.divergence}")
            audits.append(report.fps)
            fps, stepped = _bare_step_guard(run)
            bares.append(fps)
        ratios = [b / a for a, b in zip(audits, bares, strict=True)]
        audit_fps = statistics.median(audits)
        return {"env": env_id, "frames": report.frames_resimulated, "repeats": repeats,
                "step_guard_frames": stepped,
                "train_fps": round(train_fps, 1), "audit_fps": round(audit_fps, 1),
                "step_guard_fps": round(statistics.median(bares), 1),
                "audit_vs_step_guard": round(statistics.median(ratios), 3),
                "audit_vs_step_guard_range": [round(min(ratios), 3), round(max(ratios), 3)],
                "audit_fps_each": [round(a, 1) for a in audits],
                "step_guard_fps_each": [round(b, 1) for b in bares],
                "audit_vs_train": round(audit_fps / train_fps, 2)}
    finally:
        run.close()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=5_000)
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--envs", default=",".join(ENVS))
    args = p.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for env_id in args.envs.split(","):
            rows.append(measure(env_id, args.frames, args.repeats,
                                Path(d) / env_id.replace("/", "_")))
    load = os.getloadavg()
    print(f"{'env':24} {'frames':>7} {'train fps':>10} {'audit fps':>10} "
          f"{'step+guard fps':>15} {'limit/audit':>12} {'range':>13} {'audit/train':>12}"
          "   (medians of the repeats)")
    for r in rows:
        print(f"{r['env']:24} {r['frames']:>7} {r['train_fps']:>10.0f} {r['audit_fps']:>10.0f} "
              f"{r['step_guard_fps']:>15.0f} {r['audit_vs_step_guard']:>11.2f}x "
              f"{r['audit_vs_step_guard_range'][0]:>6.2f}-{r['audit_vs_step_guard_range'][1]:.2f}x "
              f"{r['audit_vs_train']:>11.1f}x")
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores")
    print(json.dumps({"rows": rows, "loadavg": load, "cpus": os.cpu_count()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())

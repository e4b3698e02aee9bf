"""Audit speed: frames/s of `service.audit.check.audit` against the run's training fps and against
bare env.step + guard on the same env with the same actions (the audit's limit: it must step
the env and run the detectors on every frame), in this one process.

    python -m bench.audit_speed [--frames 5000] [--envs simguard/ThinWall-v0,Hopper-v5]

Prints a table and one JSON line (the machine's load average included: it is shared).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from detectors import DETECTOR_ORDER
from service import Run
from service.audit.check import audit, chosen_profile
from service.audit.options import AuditOptions
from service.envs import audit_env
from service.learner import ActionCodec
from service.presets import preset_config

ENVS = ("simguard/ThinWall-v0", "simguard/GatePush-v0", "Hopper-v5", "Humanoid-v5")


def _bare_step_guard(run: Run) -> float:
    """fps of env.reset/env.step + the guard alone over the run's stored episodes and
    actions, built as the audit builds its env."""
    st = run.storage
    arrays = [st.read_block(j) for j in sorted(st.blocks)]
    seeds = dict(st.db.rows("SELECT episode, seed FROM episodes WHERE run_id=?", (run.id,)))
    env = audit_env(run.config, chosen_profile(AuditOptions(), run.config),
                    run.config.guard_detectors or DETECTOR_ORDER)
    codec = ActionCodec.for_space(env.action_space, run.config.action_bins)
    actions = [codec.to_env(a) for b in arrays for a in b["action"]]
    episodes = np.concatenate([b["episode"] for b in arrays])
    n, episode = 0, None
    t0 = time.perf_counter()
    for i, action in enumerate(actions):
        e = int(episodes[i])
        if e != episode:
            episode = e
            if e in seeds:
                env.reset(seed=int(seeds[e]))
        if e not in seeds:  # its reset seed is gone: no re-simulation from its start
            continue
        env.step(action)
        n += 1
    seconds = time.perf_counter() - t0
    env.close()
    return n / seconds


def measure(env_id: str, frames: int, data_dir: Path) -> dict[str, Any]:
    cfg = preset_config(env_id, seed=1, replay_capacity=max(2_000, frames // 2 // 500 * 500),
                        block_size=500, learning_starts=500)
    run = Run.create(cfg, data_dir)
    try:
        t0 = time.perf_counter()
        run.step(frames)
        train_fps = frames / (time.perf_counter() - t0)
        run.commit_checkpoint("close")
        report = audit(run.storage, run.config, AuditOptions())
        assert report.divergence is None, report.divergence
        bare = _bare_step_guard(run)
        return {"env": env_id, "frames": report.frames_resimulated,
                "train_fps": round(train_fps, 1), "audit_fps": round(report.fps, 1),
                "step_guard_fps": round(bare, 1),
                "audit_vs_step_guard": round(bare / report.fps, 3),
                "audit_vs_train": round(report.fps / train_fps, 2)}
    finally:
        run.close()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=5_000)
    p.add_argument("--envs", default=",".join(ENVS))
    args = p.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for env_id in args.envs.split(","):
            rows.append(measure(env_id, args.frames, Path(d) / env_id.replace("/", "_")))
    load = os.getloadavg()
    print(f"{'env':24} {'frames':>7} {'train fps':>10} {'audit fps':>10} "
          f"{'step+guard fps':>15} {'limit/audit':>12} {'audit/train':>12}")
    for r in rows:
        print(f"{r['env']:24} {r['frames']:>7} {r['train_fps']:>10.0f} {r['audit_fps']:>10.0f} "
              f"{r['step_guard_fps']:>15.0f} {r['audit_vs_step_guard']:>11.2f}x "
              f"{r['audit_vs_train']:>11.1f}x")
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores")
    print(json.dumps({"rows": rows, "loadavg": load, "cpus": os.cpu_count()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())

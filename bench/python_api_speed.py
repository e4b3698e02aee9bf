"""The README's Python API example against `simguard train` with the same config:
`python bench/python_api_speed.py [--frames 6000] [--pairs 2] [--json F]`.

Each side trains in a fresh process (torch starts with its own thread count there, one per
core), alternating API and CLI so that drift of a shared machine hits both alike. The API
side calls only what the README shows (`Run.create`, `run.step`): its speed is the CLI's only
if `Run` sets torch's threads itself. Prints frames/s of each, the ratio and the load average.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = dict(env_id="Hopper-v5", seed=1, algo="double_dqn", loss="huber",
              replay_capacity=100_000, block_size=1_000, on_violation="rollback")
API = """
import json, sys, tempfile, time
import torch
from service import Run, RunConfig
threads_at_start = torch.get_num_threads()
config = RunConfig(**json.loads(sys.argv[1]))
with tempfile.TemporaryDirectory() as d:
    run = Run.create(config, d)
    t0 = time.perf_counter()
    run.step(int(sys.argv[2]))
    seconds = time.perf_counter() - t0
    used = torch.get_num_threads()
    run.close()
print(json.dumps({"fps": int(sys.argv[2]) / seconds, "torch_threads": used,
                  "torch_threads_at_start": threads_at_start}))
"""


def api_fps(frames: int) -> dict[str, float]:
    out = subprocess.run([sys.executable, "-c", API, json.dumps(CONFIG), str(frames)], cwd=ROOT,
                         capture_output=True, text=True, check=True)
    result: dict[str, float] = json.loads(out.stdout.splitlines()[-1])
    return result


def cli_fps(frames: int) -> float:
    flags = [f"--{k.replace('_', '-')}={v}" for k, v in CONFIG.items() if k != "env_id"]
    with tempfile.TemporaryDirectory() as d:
        out = subprocess.run([sys.executable, "-m", "service.cli", "train", CONFIG["env_id"],
                              "--frames", str(frames), "--data-dir", d, *flags], cwd=ROOT,
                             capture_output=True, text=True, check=True)
    # the last progress line: frames done over the seconds since training began
    rates = re.findall(r"\) ([\d,]+) fps", out.stderr)
    if not rates:
        raise RuntimeError(f"no progress line in the CLI's output:\n{out.stderr}")
    return float(rates[-1].replace(",", ""))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=6000)
    ap.add_argument("--pairs", type=int, default=2)
    ap.add_argument("--json", help="also write the JSON result here")
    args = ap.parse_args()
    load_before = os.getloadavg()
    api, cli, threads = [], [], []
    for _ in range(args.pairs):
        a = api_fps(args.frames)
        api.append(a["fps"])
        threads.append((a["torch_threads_at_start"], a["torch_threads"]))
        cli.append(cli_fps(args.frames))
    result = {
        "frames": args.frames, "pairs": args.pairs, "config": CONFIG,
        "api_fps": [round(x, 1) for x in api], "cli_fps": [round(x, 1) for x in cli],
        "api_fps_median": round(statistics.median(api), 1),
        "cli_fps_median": round(statistics.median(cli), 1),
        "ratio_api_over_cli": round(statistics.median(api) / statistics.median(cli), 3),
        "api_torch_threads": threads, "cpus": os.cpu_count(),
        "load_average": {"before": [round(x, 2) for x in load_before],
                         "after": [round(x, 2) for x in os.getloadavg()]}}
    print(json.dumps(result, indent=2))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    print(f"Python API {result['api_fps_median']} fps, CLI {result['cli_fps_median']} fps, "
          f"ratio {result['ratio_api_over_cli']} (torch threads at start / in use: {threads}), "
          f"load average {result['load_average']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Start-up of the `simguard` commands that do not train, and of `scripts/run.sh`:
`python -m bench.cli_startup [--repeats 5] [--run-sh] [--json F]`.

Each command runs in a fresh process (wall clock, median of --repeats) and is run once more
with `-X importtime` to list which of torch, mujoco and gymnasium it imported. The data
directory holds one small run trained here first (not timed). `--run-sh` also times
`scripts/setup.sh` when it has nothing to install, and `scripts/run.sh` from its start to the
first 200 of the daemon's /healthz (a temporary data directory and a free port; the daemon is
stopped with SIGTERM right after).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
SIMGUARD = str(Path(sys.executable).with_name("simguard"))
HEAVY = ("torch", "mujoco", "gymnasium")
SMALL = ["--replay-capacity", "400", "--block-size", "100", "--hidden-sizes", "16",
         "--learning-starts", "50", "--batch-size", "16"]


def commands(data: Path, scratch: Path) -> dict[str, list[str]]:
    return {
        "simguard --help": ["--help"],
        "simguard runs": ["runs", "--data-dir", str(data)],
        "simguard runs (missing data dir)": ["runs", "--data-dir", str(scratch / "missing")],
        "simguard train --replay-capacity -5": [
            "train", "CartPole-v1", "--frames", "1", "--data-dir", str(scratch / "unused"),
            "--replay-capacity", "-5"],
        "simguard train --help": ["train", "--help"],
        "simguard openapi": ["openapi", "-o", str(scratch / "openapi.yaml")],
    }


def timed(argv: list[str], repeats: int) -> list[float]:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run([SIMGUARD, *argv], cwd=ROOT, capture_output=True, check=False)
        times.append(time.perf_counter() - t0)
    return times


def heavy_imports(argv: list[str]) -> list[str]:
    proc = subprocess.run([sys.executable, "-X", "importtime", "-c",
                           "import sys; from service.cli import main; sys.exit(main())", *argv],
                          cwd=ROOT, capture_output=True, text=True, check=False)
    names = {line.rsplit("|", 1)[-1].strip() for line in proc.stderr.splitlines()
             if line.startswith("import time:")}
    return [m for m in HEAVY if m in names]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def serve_once(data: Path) -> float:
    """Seconds from `bash scripts/run.sh` to the first 200 of /healthz."""
    port = free_port()
    env = {**os.environ, "SIMGUARD_PORT": str(port), "SIMGUARD_DATA_DIR": str(data)}
    t0 = time.perf_counter()
    proc = subprocess.Popen(["bash", "scripts/run.sh"], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        while True:
            if proc.poll() is not None:
                raise RuntimeError(f"scripts/run.sh exited with {proc.returncode}")
            if time.perf_counter() - t0 > 120:
                raise RuntimeError("scripts/run.sh did not serve within 120 s")
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=1) as r:
                    if r.status == 200:
                        break
            except (urllib.error.URLError, OSError):
                time.sleep(0.05)
        serve_s = time.perf_counter() - t0
    finally:
        proc.send_signal(signal.SIGTERM)  # run.sh execs the daemon: this is its pid
        try:
            proc.wait(60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return serve_s


def time_run_sh(scratch: Path) -> dict[str, float]:
    """setup.sh alone, then run.sh twice on one data directory: the first start creates the
    default run, the second resumes it (the README's "second start")."""
    t0 = time.perf_counter()
    subprocess.run(["bash", "scripts/setup.sh"], cwd=ROOT, check=True, capture_output=True)
    setup_s = time.perf_counter() - t0
    data = scratch / "run-sh-data"
    first = serve_once(data)
    second = serve_once(data)
    return {"setup_sh_s": round(setup_s, 3), "first_start_to_healthz_s": round(first, 3),
            "second_start_to_healthz_s": round(second, 3)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--run-sh", action="store_true", help="also time scripts/run.sh")
    ap.add_argument("--json", metavar="FILE", help="also write the result here")
    args = ap.parse_args()
    result: dict[str, Any] = {"load_average_1m_before": round(os.getloadavg()[0], 2),
                              "commands": {}}
    with tempfile.TemporaryDirectory(prefix="simguard-cli-bench-") as tmp:
        scratch = Path(tmp)
        data = scratch / "data"
        subprocess.run([SIMGUARD, "train", "CartPole-v1", "--frames", "300", "--data-dir",
                        str(data), *SMALL], cwd=ROOT, check=True, capture_output=True)
        print(f"{'command':40} {'median s':>9} {'min s':>7} {'max s':>7}  imports")
        for name, argv in commands(data, scratch).items():
            times = timed(argv, args.repeats)
            heavy = heavy_imports(argv)
            row = {"median_s": round(statistics.median(times), 3),
                   "min_s": round(min(times), 3), "max_s": round(max(times), 3),
                   "heavy_imports": heavy}
            result["commands"][name] = row
            print(f"{name:40} {row['median_s']:9.2f} {row['min_s']:7.2f} {row['max_s']:7.2f}  "
                  f"{', '.join(heavy) or '-'}", flush=True)
        if args.run_sh:
            result["run_sh"] = time_run_sh(scratch)
            r = result["run_sh"]
            print(f"scripts/setup.sh, nothing to install: {r['setup_sh_s']:.2f} s; scripts/run.sh"
                  f" to /healthz 200: first start {r['first_start_to_healthz_s']:.2f} s, second "
                  f"start {r['second_start_to_healthz_s']:.2f} s")
    result["load_average_1m_after"] = round(os.getloadavg()[0], 2)
    print(json.dumps(result, indent=2))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())

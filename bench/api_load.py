"""Load test of the REST API: `python bench/api_load.py [--pollers 20] [--busy 2] [--json F]`.

One daemon (real uvicorn on 127.0.0.1) trains one run. Phases alternate, no load / load, so
that drift of a shared machine hits both alike: under load, N pollers each GET
/api/v1/runs/{id} and /api/v1/runs/{id}/metrics?since=... (incremental, with If-None-Match
like a browser) every --interval-s. Reported: p50/p99 latency, errors, and the run's frames per
second with and without load (the worker's own per-interval measure, from the metrics series).
`--busy N` starts N busy-loop processes for the whole measurement: a machine loaded by other
work. Targets: p99 <= 20 ms (quiet) or <= 50 ms (--busy), no errors, and when quiet an fps drop
of at most 15 % under the pollers.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parents[1]
RUN = dict(env_id="InvertedPendulum-v5", seed=3, hidden_sizes=[64, 64], replay_capacity=20_000,
           block_size=1_000, learning_starts=1_000, epsilon_decay_frames=20_000)


def start_daemon(data: Path, port: int) -> subprocess.Popen[bytes]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "service.serve_cli", "serve", "--host", "127.0.0.1", "--port",
         str(port), "--data-dir", str(data), "--no-default-run", "--max-concurrent-runs", "1"],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/readyz", timeout=2).status_code == 200:
                return proc
        except httpx.HTTPError:
            time.sleep(0.2)
    proc.kill()
    raise RuntimeError("the daemon did not become ready within 60 s")


class Conn:
    """A minimal keep-alive HTTP/1.1 GET client: the load generator should cost the shared
    CPUs as little as possible (httpx costs about as much CPU as the server it measures)."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.reader, self.writer = reader, writer

    @classmethod
    async def open(cls, port: int) -> Conn:
        return cls(*await asyncio.open_connection("127.0.0.1", port))

    async def get(self, target: str, etag: str | None) -> tuple[int, dict[str, str], bytes]:
        extra = f"If-None-Match: {etag}\r\n" if etag else ""
        self.writer.write(f"GET {target} HTTP/1.1\r\nHost: 127.0.0.1\r\n{extra}\r\n".encode())
        head = (await self.reader.readuntil(b"\r\n\r\n")).decode("latin-1").split("\r\n")
        status = int(head[0].split()[1])
        headers = {k.lower(): v.strip() for k, _, v in (h.partition(":") for h in head[1:] if h)}
        body = await self.reader.readexactly(int(headers.get("content-length", "0")))
        return status, headers, body

    def close(self) -> None:
        self.writer.close()


async def poller(port: int, run_id: str, interval: float, until: float, lat: list[float],
                 errors: list[str], offset: float) -> None:
    tags: dict[str, str] = {}
    since = -1
    # independent clients do not poll in lockstep: each starts at its own phase
    await asyncio.sleep(offset)
    conn = await Conn.open(port)
    try:
        while time.monotonic() < until:
            t_next = time.monotonic() + interval
            for kind in ("run", "metrics"):
                target = f"/api/v1/runs/{run_id}"
                if kind == "metrics":
                    target += f"/metrics?since={since}"
                t0 = time.perf_counter()
                try:
                    status, headers, body = await conn.get(target, tags.get(kind))
                except (OSError, asyncio.IncompleteReadError, ValueError) as exc:
                    errors.append(f"{kind}: {exc!r}")
                    conn.close()
                    conn = await Conn.open(port)
                    continue
                lat.append(time.perf_counter() - t0)
                if status not in (200, 304):
                    errors.append(f"{kind}: HTTP {status}")
                elif status == 200:
                    tags[kind] = headers.get("etag", "")
                    if kind == "metrics":
                        since = json.loads(body)["next_since"]
            await asyncio.sleep(max(0.0, t_next - time.monotonic()))
    finally:
        conn.close()


async def load_phase(port: int, run_id: str, n: int, interval: float,
                     seconds: float) -> tuple[list[float], list[str]]:
    lat: list[float] = []
    errors: list[str] = []
    until = time.monotonic() + seconds
    rng = random.Random(n)  # seeded: the same phases every run
    await asyncio.gather(*(poller(port, run_id, interval, until, lat, errors,
                                  rng.uniform(0, interval)) for _ in range(n)))
    return lat, errors


class FpsSampler(threading.Thread):
    """Reads the run's live fps (the worker's per-interval measure) twice a second in both
    phases alike. Not from the metrics series: a rollback deletes the samples it rewinds."""

    def __init__(self, base: str, run_id: str) -> None:
        super().__init__(daemon=True)
        self.url, self.samples = f"{base}/api/v1/runs/{run_id}", []
        self.done = threading.Event()

    def run(self) -> None:
        with httpx.Client(timeout=10) as client:
            while not self.done.wait(0.5):
                r = client.get(self.url).json()
                if r["state"] == "running" and r["fps"]:
                    self.samples.append((time.time(), float(r["fps"])))

    def mean(self, t0: float, t1: float) -> float:
        inside = [f for t, f in self.samples if t0 < t <= t1]
        if not inside:
            raise RuntimeError(f"no fps samples between t={t0} and t={t1}")
        return statistics.fmean(inside)


def start_busy(n: int) -> list[subprocess.Popen[bytes]]:
    """n processes that spin on a core each until killed."""
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process and its children that were waited for (Linux)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def frame_now(base: str, run_id: str) -> int:
    return int(httpx.get(f"{base}/api/v1/runs/{run_id}", timeout=10).json()["frame"])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pollers", type=int, default=20)
    ap.add_argument("--interval-s", type=float, default=0.25, help="per poller (default 0.25)")
    ap.add_argument("--phase-s", type=float, default=8.0)
    ap.add_argument("--rounds", type=int, default=4, help="no-load/load pairs")
    ap.add_argument("--port", type=int, default=8765)
    ap.add_argument("--busy", type=int, default=0,
                    help="busy-loop processes running through the measurement (default 0)")
    ap.add_argument("--json", help="also write the JSON result here")
    args = ap.parse_args()
    base = f"http://127.0.0.1:{args.port}"
    with tempfile.TemporaryDirectory() as tmp:
        proc = start_daemon(Path(tmp) / "data", args.port)
        try:
            result = measure(base, args, proc.pid)
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.wait(60)
    print(json.dumps(result, indent=2))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    rows = [("pollers", args.pollers), ("requests", result["requests"]),
            ("errors", result["errors"]), ("p50 latency ms", result["p50_ms"]),
            ("p99 latency ms", result["p99_ms"]), ("fps without load", result["fps_no_load"]),
            ("fps with load", result["fps_load"]), ("fps drop %", result["fps_drop_pct"]),
            ("server CPU share", result["server_cpu_share"]),
            ("pollers CPU share", result["pollers_cpu_share"]), ("busy processes", args.busy),
            ("load average", result["load_average"])]
    for k, v in rows:
        print(f"{k:<18} {v}")
    return 0 if result["pass"] else 1


def measure(base: str, args: argparse.Namespace, server_pid: int) -> dict[str, Any]:
    run_id = httpx.post(f"{base}/api/v1/runs", json=RUN, timeout=60).json()["id"]
    while frame_now(base, run_id) < RUN["learning_starts"] + 1_000:  # past warm-up: learning
        time.sleep(0.5)
    load_before = os.getloadavg()
    busy = start_busy(args.busy)
    try:
        return measure_phases(base, args, server_pid, run_id, load_before)
    finally:
        for p in busy:
            p.kill()
            p.wait()


def measure_phases(base: str, args: argparse.Namespace, server_pid: int, run_id: str,
                   load_before: tuple[float, float, float]) -> dict[str, Any]:
    lat: list[float] = []
    errors: list[str] = []
    sampler = FpsSampler(base, run_id)
    sampler.start()
    quiet: list[tuple[float, float]] = []
    loaded: list[tuple[float, float]] = []
    cpu = {"server": 0.0, "pollers": 0.0, "wall": 0.0}  # during the loaded phases
    for _ in range(args.rounds):
        for phase in (quiet, loaded):
            t0 = time.time()
            if phase is loaded:
                s0, c0 = cpu_seconds(server_pid), time.process_time()
                la, er = asyncio.run(load_phase(args.port, run_id, args.pollers, args.interval_s,
                                                args.phase_s))
                cpu["server"] += cpu_seconds(server_pid) - s0
                cpu["pollers"] += time.process_time() - c0
                cpu["wall"] += time.time() - t0
                lat += la
                errors += er
            else:
                time.sleep(args.phase_s)
            # the first second still reports the previous phase's interval
            phase.append((t0 + 1.0, time.time()))
    sampler.done.set()
    sampler.join()
    per_q = [sampler.mean(*p) for p in quiet]
    per_l = [sampler.mean(*p) for p in loaded]
    fps_q, fps_l = statistics.fmean(per_q), statistics.fmean(per_l)
    lat.sort()
    p99 = lat[min(len(lat) - 1, int(0.99 * len(lat)))] * 1000
    drop = (1 - fps_l / fps_q) * 100
    p99_target = 50 if args.busy else 20
    return {
        "pollers": args.pollers, "interval_s": args.interval_s, "phase_s": args.phase_s,
        "rounds": args.rounds, "requests": len(lat), "errors": len(errors),
        "error_samples": errors[:5], "p50_ms": round(lat[len(lat) // 2] * 1000, 2),
        "p99_ms": round(p99, 2), "fps_no_load": round(fps_q, 1), "fps_load": round(fps_l, 1),
        "fps_drop_pct": round(drop, 1), "cpus": os.cpu_count(),
        "fps_by_round": [[round(q, 1), round(x, 1)] for q, x in zip(per_q, per_l, strict=True)],
        "server_cpu_share": round(cpu["server"] / cpu["wall"], 3),
        "pollers_cpu_share": round(cpu["pollers"] / cpu["wall"], 3),
        "busy": args.busy,
        # 1, 5 and 15 min, before the busy processes started and after the last phase
        "load_average": {"before": [round(x, 2) for x in load_before],
                         "after": [round(x, 2) for x in os.getloadavg()]},
        "pass": p99 <= p99_target and not errors and (args.busy or drop <= 15),
        "criteria": f"p99 <= {p99_target} ms, no errors"
                    + ("" if args.busy else ", fps drop <= 15%")}


if __name__ == "__main__":
    sys.exit(main())

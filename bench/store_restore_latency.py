"""Restore latency and collection speed on the embedded store against the cluster store
(PostgreSQL) at the same capacity.

`python bench/store_restore_latency.py --database postgresql://user@host:port/db
 [--capacity 100000] [--rewinds 500,2000,10000] [--repeats 7] [--modes exact,paper] [--json F]`

For each store a CartPole-v1 run collects capacity + 12,000 frames (as bench/restore_latency.py
does: training every 8 frames, so checkpoints hold real Adam state, and the ring is full so long
rewinds need evicted blocks back from the store), timed as frames/s with the block commits in
it. Then, per rewind R and mode: restore to now - R (wall time of `run.restore`, its commit
included), and collect the R frames again. The PostgreSQL run gets a database of its own on the
given server (created and dropped here). Target (issue 14): restore latency through PostgreSQL
<= 3x the embedded store's at 100k capacity.
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import sys
import tempfile
import time
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit, urlunsplit

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.restore_latency import latency_config, timed_restores
from service import Run
from service.storage.location import StoreLocation


def measure(where: StoreLocation, capacity: int, rewinds: list[int], repeats: int,
            modes: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {"store": "postgresql" if where.clustered else "embedded",
                           "capacity": capacity, "results": {}}
    with Run.create(latency_config(capacity), where) as run:
        frames = capacity + 12_000
        t0 = time.perf_counter()
        run.step(frames)
        out["collect_frames_per_s"] = frames / (time.perf_counter() - t0)
        out["stored_bytes"] = run.storage.total_bytes()
        for mode in modes:
            for r, row in timed_restores(run, rewinds, repeats, mode).items():
                out["results"][f"{mode} {r}"] = {k: v for k, v in row.items()
                                                 if k != "frames_discarded"}
    return out


def _with_db(url: str, name: str) -> str:
    return urlunsplit(urlsplit(url)._replace(path=f"/{name}"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--database", default=os.environ.get("SIMGUARD_DATABASE"),
                    help="a PostgreSQL server's URL (a database is made on it and dropped)")
    ap.add_argument("--capacity", type=int, default=100_000)
    ap.add_argument("--rewinds", default="500,2000,10000")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--modes", default="exact,paper")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    if not args.database:
        ap.error("--database: a postgresql:// URL is needed (.ci/postgres.sh start DIR prints one)")
    import psycopg

    torch.set_num_threads(1)
    rewinds = [int(x) for x in args.rewinds.split(",")]
    modes = args.modes.split(",")
    name = f"simguard_bench_{secrets.token_hex(4)}"
    with psycopg.connect(args.database, autocommit=True) as admin:
        admin.execute(f"CREATE DATABASE {name}")
    try:
        with tempfile.TemporaryDirectory() as d:
            results = [measure(StoreLocation(Path(d) / "embedded"), args.capacity, rewinds,
                               args.repeats, modes),
                       measure(StoreLocation(Path(d) / "cluster", _with_db(args.database, name)),
                               args.capacity, rewinds, args.repeats, modes)]
    finally:
        with psycopg.connect(args.database, autocommit=True) as admin:
            admin.execute(f"DROP DATABASE IF EXISTS {name} WITH (FORCE)")
    embedded, cluster = results
    keys = list(embedded["results"])
    print(f"\ncapacity {args.capacity}: median ms of run.restore (its commit included), "
          f"{args.repeats} repeats")
    print(f"{'restore':14s} {'embedded':>9s} {'postgres':>9s} {'ratio':>6s}")
    ratios = {}
    for k in keys:
        e, c = embedded["results"][k]["median_ms"], cluster["results"][k]["median_ms"]
        ratios[k] = c / e
        print(f"{k:14s} {e:9.1f} {c:9.1f} {c / e:6.2f}")
    print(f"collect frames/s: embedded {embedded['collect_frames_per_s']:.0f}, postgres "
          f"{cluster['collect_frames_per_s']:.0f}")
    summary: dict[str, Any] = {"capacity": args.capacity, "stores": results,
                               "ratio_postgres_over_embedded": ratios,
                               "within_3x": all(v <= 3 for v in ratios.values()),
                               "load_average_1m": os.getloadavg()[0]}
    print(json.dumps({k: v for k, v in summary.items() if k != "stores"}, indent=2))
    if args.json:
        args.json.write_text(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()

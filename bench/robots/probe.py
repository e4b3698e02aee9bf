"""Probe every corpus model in its own subprocess: raw env (no guard), random then zero actions.

Why a subprocess per model: a MuJoCo fatal error (or a segfault in a plugin) kills the whole
interpreter, and one bad model must not hide the results of the others.

    python -m bench.robots.probe [--steps N] [--only SUBSTRING]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from typing import Any

import mujoco
import numpy as np


def probe_one(name: str, steps: int, seed: int = 0) -> dict[str, Any]:
    """Run ``steps`` random and ``steps // 3`` zero-action env steps on one model."""
    from bench.robots.corpus import GEOM_TYPES, make_env, spec

    ms = spec(name)
    env = make_env(ms, max_episode_steps=10**9)
    base = env.unwrapped
    model, data = base.model, base.data
    env.reset(seed=seed)
    env.action_space.seed(seed)
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    warnings: dict[str, int] = {}
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    finite = True
    t0 = time.perf_counter()
    for i in range(steps + steps // 3):
        action = rng.uniform(low, high).astype(np.float32) if i < steps else zero
        obs, *_ = env.step(action)
        finite = finite and bool(np.all(np.isfinite(obs)))
        for w in range(len(data.warning)):
            if data.warning[w].number:
                key = mujoco.mjtWarning(w).name.removeprefix("mjWARN_")
                warnings[key] = warnings.get(key, 0) + int(data.warning[w].number)
                data.warning[w].number = 0
    elapsed = time.perf_counter() - t0
    geoms = sorted({GEOM_TYPES[t] for t in model.geom_type.tolist()})
    env.close()
    return {
        "name": ms.name, "package": ms.package, "nq": model.nq, "nv": model.nv, "nu": model.nu,
        "nbody": model.nbody, "ngeom": model.ngeom, "geoms": geoms, "frame_skip": ms.frame_skip,
        "us_per_step": elapsed / (steps + steps // 3) * 1e6, "warnings": warnings,
        "finite": finite, "status": "ok" if finite and not warnings else "warn",
    }


def _run_child(name: str, steps: int, timeout: float) -> dict[str, Any]:
    cmd = [sys.executable, "-m", "bench.robots.probe", "--child", name, "--steps", str(steps)]
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        return {"name": name, "status": "timeout"}
    for line in reversed(res.stdout.splitlines()):
        if line.startswith("{"):
            return json.loads(line)
    tail = (res.stderr.strip().splitlines() or [f"exit {res.returncode}"])[-1]
    return {"name": name, "status": f"crash (rc={res.returncode}): {tail[:160]}"}


def _fmt(r: dict[str, Any]) -> str:
    if "nq" not in r:
        return f"{r['name']:34s} {r['status']}"
    return (f"{r['name']:34s} {r['package']:18s} nq={r['nq']:3d} nv={r['nv']:3d} nu={r['nu']:3d} "
            f"nbody={r['nbody']:3d} ngeom={r['ngeom']:3d} skip={r['frame_skip']:2d} "
            f"{r['us_per_step']:8.0f} us/step warn={r['warnings'] or '-'} {r['status']} "
            f"[{','.join(r['geoms'])}]")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--only", default="", help="probe only names containing this")
    parser.add_argument("--timeout", type=float, default=300.0)
    parser.add_argument("--child", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--no-coverage", action="store_true")
    args = parser.parse_args(argv)
    if args.child is not None:
        print(json.dumps(probe_one(args.child, args.steps)))
        return 0
    from bench.robots.corpus import CORPUS, coverage

    bad = 0
    for ms in CORPUS:
        if args.only and args.only not in ms.name:
            continue
        r = _run_child(ms.name, args.steps, args.timeout)
        bad += r["status"] != "ok"
        print(_fmt(r), flush=True)
    if not args.no_coverage:
        cov = coverage([m for m in CORPUS if args.only in m.name])
        print(f"\ncoverage over {cov['n_models']} models")
        for cat, counts in cov["counts"].items():
            row = " ".join(f"{k}={v}" for k, v in counts.items())
            print(f"  {cat:11s} {row}")
        print("missing:", json.dumps(cov["missing"]))
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())

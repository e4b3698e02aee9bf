"""Issue 9's acceptance benchmark: the guard on a corpus of real robot models it was never tuned on.

    python -m bench.robots_bench [--quick] [--models a,b] [--jobs 2] [--seed 1] [--json F]
    python -m bench.robots_bench --overhead-only [--models a,b]

Every model runs in its own subprocess (`--one NAME --json-out F`): a MuJoCo error ends the
process and cannot be caught, so a crash must cost one row (exit code or signal, the last
lines of stderr, the stages it finished), never the benchmark. Per model: crash; guarded vs
raw bit-identical; flags under the model-derived defaults and whether each flagged step has a
physical sign read from the raw MjData (not from the guard); flags on clean running with a
calibrated profile; recall of faults injected between substeps (bench/robot_faults.py); the
guard's overhead on env.step (bench/overhead.py). Every RNG is
np.random.default_rng([seed, part, model_index, ...]); nothing touches global RNGs.

Where bench/robots cannot be imported, a stand-in list of gymnasium v5 envs is benchmarked.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter, deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

_ROOT = Path(__file__).resolve().parent.parent
if str(_ROOT) not in sys.path:
    sys.path.insert(0, str(_ROOT))

from bench.detectors_bench import _strict, detectors_fingerprint  # noqa: E402
from bench.fault_trials import Trial, run_trials  # noqa: E402
from bench.overhead import measure_overhead  # noqa: E402
from bench.robot_faults import ACCEPTED, ROBOT_KINDS, RobotFaultInjector  # noqa: E402
from detectors import GuardConfig, PhysicsGuard, Profile  # noqa: E402
from detectors.calibrate import calibrate  # noqa: E402

PART = {"identical": 1, "defaults": 2, "calibrate": 3, "clean": 4, "faults": 5, "overhead": 6}
STAND_IN: tuple[str, ...] = ("Hopper-v5", "Walker2d-v5", "HalfCheetah-v5", "Ant-v5",
                             "Humanoid-v5", "Pusher-v5", "Reacher-v5")
DEEP_CONTACT_M = 0.010  # a physical sign: an active contact this much deeper than its margin
IDENTICAL_EPISODE = 200  # episode length of the bit-identity run, so that it crosses resets
EXAMPLES = 3
CLEAN_PER = 50_000  # calibrated flags are reported per this many steps
TARGETS = {"calibrated_flags_per_50k": 1.0, "recall": 0.99, "recall_per_kind": 0.97,
           "same_step": 0.95, "named": 0.90, "overhead_median": 0.15, "overhead_worst": 0.40}


@dataclass(frozen=True)
class Plan:
    identical_steps: int
    default_random: int  # steps under the defaults, uniform random actions
    default_zero: int  # ... then zero actions
    calibration_steps: int
    clean_steps: int  # with the calibrated profile, 80% random then 20% zero actions
    trials: int  # per fault kind
    max_fault_step: int
    overhead_blocks: int
    overhead_block_steps: int
    timeout_s: float  # per model subprocess


FULL = Plan(1000, 3000, 1000, 20_000, 50_000, 40, 100, 40, 250, 3600.0)
QUICK = Plan(1000, 300, 100, 2000, 2000, 4, 40, 10, 100, 600.0)


# --- the corpus ---------------------------------------------------------------------------

MakeEnv = Callable[..., gym.Env]


def corpus() -> tuple[list[str], MakeEnv, Callable[[], Any] | None]:
    """(model names, make_env(name, max_episode_steps=...), coverage or None): the robot
    corpus when bench/robots/corpus.py exists, else the gymnasium stand-in."""
    try:
        from bench.robots import corpus as robots
    except ImportError:
        def make_gym(name: str, max_episode_steps: int = 1000) -> gym.Env:
            return gym.make(name, max_episode_steps=max_episode_steps)

        return list(STAND_IN), make_gym, None
    names = [m.name for m in robots.CORPUS]
    return names, robots.make_env, getattr(robots, "coverage", None)


# --- per model measurements (in the child process) ---------------------------------------

def _uniform(rng: np.random.Generator, space: Any) -> Any:
    return rng.uniform(space.low, space.high).astype(space.dtype)


def bit_identical(make: MakeEnv, name: str, steps: int, seed: list[int]) -> dict[str, Any]:
    """Raw vs guarded env, same reset seeds and actions: observations and qpos/qvel bytes."""
    raw = make(name, max_episode_steps=IDENTICAL_EPISODE)
    guarded = PhysicsGuard(make(name, max_episode_steps=IDENTICAL_EPISODE),
                           GuardConfig(profile=Profile(model=name)))
    rng = np.random.default_rng(seed)
    resets, mismatch = 0, None

    def same(a: Any, b: Any) -> bool:
        return bool(np.asarray(a).tobytes() == np.asarray(b).tobytes())

    s = int(rng.integers(2**31))
    o1, _ = raw.reset(seed=s)
    o2, _ = guarded.reset(seed=s)
    r_data, g_data = raw.unwrapped.data, guarded.unwrapped.data
    for i in range(steps):
        if not same(o1, o2) or not same(r_data.qpos, g_data.qpos) \
                or not same(r_data.qvel, g_data.qvel):
            mismatch = i
            break
        a = _uniform(rng, raw.action_space)
        o1, _, t1, u1, _ = raw.step(a)
        o2, _, t2, u2, _ = guarded.step(a)
        if (t1 or u1) != (t2 or u2):
            mismatch = i
            break
        if t1 or u1:
            s = int(rng.integers(2**31))
            o1, _ = raw.reset(seed=s)
            o2, _ = guarded.reset(seed=s)
            resets += 1
    raw.close()
    guarded.close()
    return {"identical": mismatch is None, "steps": steps, "resets": resets,
            "first_mismatch_step": mismatch}


def physical_signs(data: Any, warnings_before: Any, time_before: float, step_time: float,
                   timestep: float) -> list[str]:
    """What the raw MjData says went wrong in the step just taken (empty: nothing)."""
    signs = []
    if (data.warning.number > warnings_before).any():
        signs.append("warning")
    if not (np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()
            and np.isfinite(data.qacc).all()):
        signs.append("non_finite")
    if abs(data.time - time_before - step_time) > 0.5 * timestep:
        signs.append("time")
    if data.ncon:
        c = data.contact
        depth = (c.includemargin - c.dist)[c.exclude == 0]
        if depth.size and float(depth.max()) > DEEP_CONTACT_M:
            signs.append("deep_contact")
    return signs


def clean_running(guard: PhysicsGuard, random_steps: int, zero_steps: int,
                  rng: np.random.Generator) -> dict[str, Any]:
    """Random then zero-action steps, resets on termination or truncation: flagged steps by
    detector, and for each flagged step the physical signs found in the raw MjData."""
    base = guard.unwrapped
    data, model = base.data, base.model
    timestep = float(model.opt.timestep)
    step_time = timestep * int(base.frame_skip)
    space = guard.action_space
    zero = np.zeros(space.shape, dtype=space.dtype)
    by_detector: Counter[str] = Counter()
    flagged = no_sign = sign_steps = resets = 0
    examples: list[dict[str, Any]] = []
    no_sign_examples: list[dict[str, Any]] = []
    guard.reset(seed=int(rng.integers(2**31)))
    for i in range(random_steps + zero_steps):
        warnings_before = data.warning.number.copy()
        t0 = float(data.time)
        action = _uniform(rng, space) if i < random_steps else zero
        _, _, term, trunc, info = guard.step(action)
        signs = physical_signs(data, warnings_before, t0, step_time, timestep)
        sign_steps += bool(signs)
        found = info["violations"]
        if found:
            flagged += 1
            by_detector.update({v.detector for v in found})
            row = {"step": i, "zero_action": i >= random_steps, "signs": signs,
                   "detectors": [v.detector for v in found], "message": found[0].message}
            if len(examples) < EXAMPLES:
                examples.append(row)
            if not signs:
                no_sign += 1
                if len(no_sign_examples) < EXAMPLES:
                    no_sign_examples.append(row)
        if term or trunc or i == random_steps - 1:
            guard.reset(seed=int(rng.integers(2**31)))
            resets += 1
    steps = random_steps + zero_steps
    return {"steps": steps, "resets": resets, "flagged_steps": flagged,
            "by_detector": dict(by_detector), "no_sign_steps": no_sign,
            "physical_sign_steps": sign_steps, "examples": examples,
            "no_sign_examples": no_sign_examples}


def _named(t: Trial) -> bool:
    if t.first is None:
        return False
    if t.details.get("diverged"):
        return bool(t.first["detector"] == "instability")
    return t.first["detector"] in ACCEPTED[t.kind]


def fault_rates(trials: list[Trial]) -> dict[str, Any]:
    done = [t for t in trials if t.details.get("injected", True)]
    return {"trials": len(trials), "injected": len(done),
            "detected": sum(t.detected for t in done),
            "same_step": sum(t.same_step for t in done),
            "named": sum(_named(t) for t in done),
            "diverged": sum(bool(t.details.get("diverged")) for t in done),
            "first": dict(Counter(t.first["detector"] if t.first else "-" for t in done)),
            "clean_flags_before": sum(len(t.clean_flags) for t in trials),
            "misses": [t.to_dict() for t in done if not t.detected][:EXAMPLES]}


def measure_model(name: str, index: int, plan: Plan, seed: int, out: Path,
                  overhead_only: bool = False) -> dict[str, Any]:
    """Everything for one model, written to `out` after every stage so that a crash still
    leaves what was measured before it."""
    _, make, _ = corpus()
    result: dict[str, Any] = {"model": name, "index": index, "stages": []}

    def stage(key: str, value: Any) -> None:
        result[key] = value
        result["stages"].append(key)
        out.write_text(json.dumps(_strict(result), allow_nan=False))
        print(f"  {name}: {key} done", file=sys.stderr, flush=True)

    env = make(name)
    base = env.unwrapped
    result["model_info"] = {"nq": int(base.model.nq), "nv": int(base.model.nv),
                            "nu": int(base.model.nu), "ngeom": int(base.model.ngeom),
                            "frame_skip": int(base.frame_skip),
                            "timestep": float(base.model.opt.timestep)}
    env.close()
    cal_seed = int(np.random.default_rng([seed, PART["calibrate"], index]).integers(1, 2**31))
    if overhead_only:
        profile = calibrate(make(name), plan.calibration_steps, seed=cal_seed)
        stage("overhead", measure_overhead(lambda: make(name), plan.overhead_blocks,
                                           plan.overhead_block_steps,
                                           [seed, PART["overhead"], index],
                                           GuardConfig(profile=profile), label=name))
        return result
    stage("identical", bit_identical(make, name, plan.identical_steps,
                                     [seed, PART["identical"], index]))
    defaults = PhysicsGuard(make(name), GuardConfig(profile=Profile(model=name)))
    stage("defaults", clean_running(defaults, plan.default_random, plan.default_zero,
                                    np.random.default_rng([seed, PART["defaults"], index])))
    defaults.close()
    t0 = time.perf_counter()
    profile = calibrate(make(name), plan.calibration_steps, seed=cal_seed)
    stage("profile", {"seconds": time.perf_counter() - t0, **asdict(profile)})
    config = GuardConfig(profile=profile)
    n_random = round(plan.clean_steps * 0.8)
    guard = PhysicsGuard(make(name), config)
    stage("calibrated", clean_running(guard, n_random, plan.clean_steps - n_random,
                                      np.random.default_rng([seed, PART["clean"], index])))
    guard.close()
    faults: dict[str, Any] = {}
    try:
        probe = RobotFaultInjector(make(name))
    except ValueError as exc:  # frame_skip 1: there is no "between substeps"
        faults = {"unsupported": str(exc)}
        probe = None
    if probe is not None:
        sc = probe.scales
        faults["scales"] = {"robot_size_m": sc.robot_size, "moving_mass_kg": sc.moving_mass,
                            "kick_energy_j": sc.kick_energy_j,
                            "floor": sc.floor_geom >= 0,
                            "teleport_depth_m": [list(f.depth_m) for f in sc.floor_bodies]}
        for k, kind in enumerate(ROBOT_KINDS):
            if not probe.supports(kind):
                faults[kind] = None
                continue
            trials = run_trials(name, kind, plan.trials, plan.max_fault_step,
                                [seed, PART["faults"], index, k], config=config,
                                make_env=lambda: make(name), injector_type=RobotFaultInjector)
            faults[kind] = fault_rates(trials)
    stage("faults", faults)
    stage("overhead", measure_overhead(lambda: make(name), plan.overhead_blocks,
                                       plan.overhead_block_steps,
                                       [seed, PART["overhead"], index], config, label=name))
    return result


# --- the parent: one subprocess per model ---------------------------------------------------

def _exit_text(rc: int) -> str:
    if rc < 0:
        try:
            return f"signal {signal.Signals(-rc).name}"
        except ValueError:
            return f"signal {-rc}"
    return f"exit {rc}"


def run_child(name: str, index: int, args: argparse.Namespace, plan: Plan,
              workdir: Path) -> dict[str, Any]:
    """One model in its own process; a crash (MuJoCo fatal error, abort, timeout) is a row."""
    out = workdir / f"{index:03d}.json"
    err = workdir / f"{index:03d}.stderr"
    cmd = [sys.executable, "-m", "bench.robots_bench", "--one", name, "--json-out", str(out),
           "--seed", str(args.seed)]
    cmd += ["--quick"] if args.quick else []
    cmd += ["--overhead-only"] if args.overhead_only else []
    started = time.perf_counter()
    with err.open("w") as f:
        try:
            rc = subprocess.run(cmd, cwd=_ROOT, stdout=subprocess.DEVNULL, stderr=f,
                                timeout=plan.timeout_s, check=False).returncode
            timed_out = False
        except subprocess.TimeoutExpired:
            rc, timed_out = -int(signal.SIGKILL), True
    row: dict[str, Any] = json.loads(out.read_text()) if out.exists() else {
        "model": name, "index": index, "stages": []}
    row["seconds"] = time.perf_counter() - started
    if rc != 0 or timed_out:
        with err.open(errors="replace") as f:
            tail = list(deque((line.rstrip() for line in f if line.strip()), maxlen=8))
        row["crash"] = {"returncode": rc, "exit": "timeout" if timed_out else _exit_text(rc),
                        "stderr_tail": tail}
    else:
        row["crash"] = None
    return row


def crash_probe(workdir: Path) -> dict[str, Any]:
    """What a crashing child looks like to the parent (used by the tests): os.abort()."""
    err = workdir / "abort.stderr"
    with err.open("w") as f:
        rc = subprocess.run([sys.executable, "-c",
                             "import sys, os; print('dying', file=sys.stderr); os.abort()"],
                            stderr=f, check=False).returncode
    tail = [line.rstrip() for line in err.read_text().splitlines() if line.strip()][-8:]
    return {"returncode": rc, "exit": _exit_text(rc), "stderr_tail": tail}


# --- the report -----------------------------------------------------------------------------

def _rate(a: int, b: int) -> float | None:
    return a / b if b else None


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    kinds: dict[str, dict[str, int]] = {k: Counter() for k in ROBOT_KINDS}  # type: ignore[misc]
    for r in rows:
        for k in ROBOT_KINDS:
            f = (r.get("faults") or {}).get(k)
            if f:
                for key in ("injected", "detected", "same_step", "named", "trials"):
                    kinds[k][key] += f[key]
    total = Counter[str]()
    for k in ROBOT_KINDS:
        total.update(kinds[k])
    cal = [r["calibrated"] for r in rows if "calibrated" in r]
    cal_flags, cal_steps = sum(c["flagged_steps"] for c in cal), sum(c["steps"] for c in cal)
    dflt = [r["defaults"] for r in rows if "defaults" in r]
    over = sorted((r["overhead"]["overhead"], r["model"]) for r in rows if "overhead" in r)
    return {
        "models": len(rows), "crashes": sum(r["crash"] is not None for r in rows),
        "not_identical": [r["model"] for r in rows
                          if "identical" in r and not r["identical"]["identical"]],
        "default_flags_per_1000": _rate(1000 * sum(d["flagged_steps"] for d in dflt),
                                        sum(d["steps"] for d in dflt)),
        "default_no_sign_per_1000": _rate(1000 * sum(d["no_sign_steps"] for d in dflt),
                                          sum(d["steps"] for d in dflt)),
        "calibrated_flags": cal_flags, "calibrated_steps": cal_steps,
        "calibrated_flags_per_50k": _rate(CLEAN_PER * cal_flags, cal_steps),
        "recall": _rate(total["detected"], total["injected"]),
        "recall_per_kind": {k: _rate(v["detected"], v["injected"]) for k, v in kinds.items()},
        "same_step": _rate(total["same_step"], total["injected"]),
        "named": _rate(total["named"], total["injected"]),
        "injected": total["injected"], "not_injected": total["trials"] - total["injected"],
        "overhead_median": float(np.median([o for o, _ in over])) if over else None,
        "overhead_worst": over[-1][0] if over else None,
        "overhead_worst_model": over[-1][1] if over else None,
    }


def acceptance(s: dict[str, Any]) -> list[tuple[str, str, bool | None]]:
    """(target, measured, passed) rows; passed None when nothing was measured."""
    def pct(x: float | None) -> str:
        return "-" if x is None else f"{100 * x:.1f}%"

    def at_least(x: float | None, t: float) -> bool | None:
        return None if x is None else x >= t

    def at_most(x: float | None, t: float) -> bool | None:
        return None if x is None else x <= t

    per_kind = [v for v in s["recall_per_kind"].values() if v is not None]
    worst_kind = min(per_kind) if per_kind else None
    t = TARGETS
    return [
        ("no crash", f"{s['crashes']} of {s['models']}", s["crashes"] == 0),
        ("guarded == raw, bit for bit", f"{len(s['not_identical'])} differ",
         not s["not_identical"]),
        ("calibrated clean flags <= 1 per 50,000",
         f"{s['calibrated_flags']} in {s['calibrated_steps']}"
         + (f" ({s['calibrated_flags_per_50k']:.2f}/50k)"
            if s["calibrated_flags_per_50k"] is not None else ""),
         at_most(s["calibrated_flags_per_50k"], t["calibrated_flags_per_50k"])),
        ("fault recall >= 99%", f"{pct(s['recall'])} of {s['injected']}",
         at_least(s["recall"], t["recall"])),
        ("recall per kind >= 97%",
         ", ".join(f"{k} {pct(v)}" for k, v in s["recall_per_kind"].items()),
         at_least(worst_kind, t["recall_per_kind"])),
        ("same step >= 95%", pct(s["same_step"]), at_least(s["same_step"], t["same_step"])),
        ("named >= 90%", pct(s["named"]), at_least(s["named"], t["named"])),
        ("overhead median model <= 15%", pct(s["overhead_median"]),
         at_most(s["overhead_median"], t["overhead_median"])),
        ("overhead worst model <= 40%",
         f"{pct(s['overhead_worst'])} ({s['overhead_worst_model']})",
         at_most(s["overhead_worst"], t["overhead_worst"])),
        ("(info) default flags / no physical sign, per 1000",
         "-" if s["default_flags_per_1000"] is None else
         f"{s['default_flags_per_1000']:.2f} / {s['default_no_sign_per_1000']:.2f}", None),
    ]


def _cell_kind(f: dict[str, Any] | None) -> str:
    if not f:
        return "n/a"
    return f"{f['detected']}/{f['injected']}"


def print_tables(rows: list[dict[str, Any]], summary: dict[str, Any], out: Any) -> None:
    short = {"teleport_floor": "tp_floor", "teleport_body": "tp_body", "kick": "kick",
             "nan_state": "nan_st", "nan_ctrl": "nan_ctl"}
    head = (f"{'model':24s} {'crash':>10s} {'ident':>5s} {'dflt/1k':>8s} {'nosign/1k':>9s} "
            f"{'cal/50k':>8s} " + " ".join(f"{short[k]:>8s}" for k in ROBOT_KINDS)
            + f" {'ovh':>6s}")
    print(head, file=out)
    print("-" * len(head), file=out)
    for r in rows:
        crash = r["crash"]["exit"] if r["crash"] else "-"
        ident = "-" if "identical" not in r else ("yes" if r["identical"]["identical"] else "NO")
        d, c = r.get("defaults"), r.get("calibrated")
        dflt = f"{1000 * d['flagged_steps'] / d['steps']:.2f}" if d else "-"
        nosign = f"{1000 * d['no_sign_steps'] / d['steps']:.2f}" if d else "-"
        cal = f"{CLEAN_PER * c['flagged_steps'] / c['steps']:.1f}" if c else "-"
        faults = r.get("faults") or {}
        kinds = " ".join(f"{_cell_kind(faults.get(k)):>8s}" for k in ROBOT_KINDS)
        ovh = f"{100 * r['overhead']['overhead']:5.1f}%" if "overhead" in r else "-"
        print(f"{r['model'][:24]:24s} {crash:>10s} {ident:>5s} {dflt:>8s} {nosign:>9s} "
              f"{cal:>8s} {kinds} {ovh:>6s}", file=out)
    print(file=out)
    for r in rows:
        for key in ("defaults", "calibrated"):
            for ex in (r.get(key) or {}).get("examples", []):
                print(f"  {r['model']} {key} step {ex['step']} signs={ex['signs'] or 'none'}: "
                      f"{ex['message'][:150]}", file=out)
        if r["crash"]:
            print(f"  {r['model']} CRASH {r['crash']['exit']} after {r['stages']}: "
                  f"{' | '.join(r['crash']['stderr_tail'][-3:])[:300]}", file=out)
    print(file=out)
    w = max(len(a) for a, _, _ in acceptance(summary))
    for target, measured, ok in acceptance(summary):
        verdict = "-" if ok is None else ("pass" if ok else "FAIL")
        print(f"{target:{w}s}  {verdict:4s}  {measured}", file=out)


def print_coverage(coverage: Callable[[], Any] | None, out: Any) -> Any:
    """Print the corpus' coverage table (whatever form coverage() returns); returns it."""
    if coverage is None:
        print("(stand-in corpus: gymnasium v5 envs; bench/robots/corpus.py not found)", file=out)
        return None
    cov = coverage()
    if isinstance(cov, str):
        print(cov, file=out)
    elif isinstance(cov, dict):
        for k, v in cov.items():
            if isinstance(v, dict) and len(v) > 20:
                print(f"{k!s:32s} {len(v)} entries (see --json)", file=out)
            elif isinstance(v, dict):
                print(f"{k}:", file=out)
                for k2, v2 in v.items():
                    print(f"  {k2!s:30s} {v2}", file=out)
            else:
                print(f"{k!s:32s} {v}", file=out)
    elif isinstance(cov, list | tuple):
        for item in cov:
            print(item, file=out)
    else:
        print(cov, file=out)
    return cov


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small numbers, minutes not hours")
    parser.add_argument("--models", help="comma-separated model names (default: all)")
    parser.add_argument("--jobs", type=int, default=1, help="model subprocesses at once")
    parser.add_argument("--seed", type=int, default=1, help="base seed")
    parser.add_argument("--json", type=Path, help="write every result here")
    parser.add_argument("--overhead-only", action="store_true",
                        help="only the overhead (after a short calibration); use --jobs 1")
    parser.add_argument("--one", help=argparse.SUPPRESS)  # child: measure this model
    parser.add_argument("--json-out", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    plan = QUICK if args.quick else FULL
    names, _, coverage = corpus()
    if args.overhead_only:
        plan = Plan(**{**asdict(plan), "calibration_steps": min(plan.calibration_steps, 5000)})
    if args.one:
        if args.json_out is None:
            parser.error("--one needs --json-out")
        measure_model(args.one, names.index(args.one), plan, args.seed, args.json_out,
                      args.overhead_only)
        return 0
    chosen = names
    if args.models:
        chosen = [n.strip() for n in args.models.split(",") if n.strip()]
        unknown = sorted(set(chosen) - set(names))
        if unknown:
            parser.error(f"unknown models {unknown}; known: {names}")
    started = time.perf_counter()
    before = detectors_fingerprint()
    cov = print_coverage(coverage, sys.stderr)
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="robots_bench_") as tmp, \
            ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        futures = [pool.submit(run_child, n, names.index(n), args, plan, Path(tmp))
                   for n in chosen]
        for n, fut in zip(chosen, futures, strict=True):
            row = fut.result()
            rows.append(row)
            state = row["crash"]["exit"] if row["crash"] else "ok"
            print(f"[{time.perf_counter() - started:7.1f}s] {n}: {state} "
                  f"({row['seconds']:.1f}s)", file=sys.stderr, flush=True)
    summary = summarise(rows)
    after = detectors_fingerprint()
    print_tables(rows, summary, sys.stdout)
    if after["sha256"] != before["sha256"]:
        print("WARNING: detectors/ changed during the run; results are mixed", file=sys.stderr)
    if args.json:
        result = {"plan": asdict(plan), "seed": args.seed, "jobs": args.jobs,
                  "quick": args.quick, "overhead_only": args.overhead_only,
                  "wall_clock_s": time.perf_counter() - started, "detectors": before,
                  "detectors_changed_during_run": after != before,
                  "load_average": list(os.getloadavg()), "coverage": cov,
                  "summary": summary,
                  "acceptance": [{"target": a, "measured": m, "passed": p}
                                 for a, m, p in acceptance(summary)],
                  "models": rows}
        args.json.write_text(json.dumps(_strict(result), indent=1, allow_nan=False) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The labelled benchmark of the detectors: `python bench/detectors_bench.py [--quick] [--json F]`.

Clean running, faults injected between substeps, thin-wall tunnelling, large-timestep blow-ups
and the guard's overhead; prints a table and writes JSON. Every RNG is a
np.random.default_rng seeded from (--seed, part, env, kind); seed 0 is refused because the
profiles are calibrated on seed-0 runs.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

_HERE = Path(__file__).resolve().parent
# Run as a script, Python puts bench/ first on sys.path, where bench/scenes.py would shadow the
# top-level `scenes` package; imports must resolve against the repository root instead.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
sys.path.insert(0, str(_HERE.parent))

from bench.faults import KINDS, FaultInjector, Trial, run_trials  # noqa: E402
from bench.scenes import BlowupRun, WallShot, blowup_run, clean_run, thin_wall_suite  # noqa: E402
from detectors import GuardConfig, PhysicsGuard, Profile, shipped_profile  # noqa: E402

ENVS: tuple[str, ...] = (
    "Hopper-v5", "Walker2d-v5", "HalfCheetah-v5", "Ant-v5", "Humanoid-v5", "HumanoidStandup-v5",
    "InvertedPendulum-v5", "InvertedDoublePendulum-v5", "Swimmer-v5", "Reacher-v5", "Pusher-v5",
)
PART = {"clean_random": 1, "clean_zero": 2, "faults": 3, "sweep": 4, "wall": 5, "blowup": 6,
        "overhead": 7}


@dataclass(frozen=True)
class Plan:
    random_steps: int  # clean random-action steps per env
    zero_steps: int  # clean zero-action steps per env
    trials: int  # per env and fault kind
    max_fault_step: int
    sweep_scales: tuple[float, ...]
    sweep_trials: int
    wall_speeds: tuple[float, ...]
    wall_shots: int  # per speed, timestep and integrator
    blowup_envs: tuple[str, ...]
    blowup_factors: tuple[float, ...]
    blowup_steps: int
    overhead_envs: tuple[str, ...]
    overhead_blocks: int
    overhead_block_steps: int


SPEEDS = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 15.0, 20.0, 30.0)
FULL = Plan(4000, 1000, 150, 150, (0.3, 0.1, 0.03), 30, SPEEDS, 10,
            ("Hopper-v5", "Humanoid-v5"), (5.0, 10.0), 2000,
            ("Hopper-v5", "Humanoid-v5", "Ant-v5"), 40, 250)
QUICK = Plan(500, 100, 10, 60, (0.1,), 4, SPEEDS, 1, ("Hopper-v5", "Humanoid-v5"), (5.0, 10.0),
             300, ("Hopper-v5", "Humanoid-v5"), 10, 100)
WALL_TIMESTEPS = (0.01, 0.002)
WALL_INTEGRATORS = ("Euler", "implicitfast")


def overhead(env_id: str, blocks: int, block_steps: int, seed: list[int],
             config: GuardConfig | None = None) -> dict[str, Any]:
    """Guard vs raw env.step time on the same actions and reset seeds, interleaved in blocks
    (the order alternates per block so that drift hits both alike); median over blocks."""
    raw, guarded = gym.make(env_id), PhysicsGuard(gym.make(env_id), config)
    rng = np.random.default_rng(seed)
    low, high = raw.action_space.low, raw.action_space.high
    reset_seeds = [int(s) for s in rng.integers(2**31, size=blocks * block_steps + 1)]
    used = {id(raw): 0, id(guarded): 0}
    last_obs: dict[int, Any] = {}
    for env in (raw, guarded):
        last_obs[id(env)], _ = env.reset(seed=reset_seeds[0])
    per_block: dict[str, list[float]] = {"raw": [], "guard": [], "raw_cpu": [], "guard_cpu": []}
    identical = True
    for b in range(blocks):
        actions = rng.uniform(low, high, size=(block_steps, low.size))
        order = (raw, guarded) if b % 2 == 0 else (guarded, raw)
        for env in order:
            wall = cpu = 0
            for a in actions:
                t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
                obs, _, term, trunc, _ = env.step(a)
                cpu += time.thread_time_ns() - c0
                wall += time.perf_counter_ns() - t0
                if term or trunc:
                    used[id(env)] += 1
                    obs, _ = env.reset(seed=reset_seeds[used[id(env)]])
                last_obs[id(env)] = obs
            name = "raw" if env is raw else "guard"
            per_block[name].append(wall / block_steps / 1000.0)
            per_block[name + "_cpu"].append(cpu / block_steps / 1000.0)
        identical &= bool(np.array_equal(last_obs[id(raw)], last_obs[id(guarded)]))
    r, g = np.array(per_block["raw"]), np.array(per_block["guard"])
    return {"env": env_id, "blocks": blocks, "block_steps": block_steps,
            "raw_us": float(np.median(r)), "guard_us": float(np.median(g)),
            "overhead": float(np.median(g / r - 1.0)),
            "overhead_p10_p90": [float(x) for x in np.percentile(g / r - 1.0, [10, 90])],
            # Fastest block of each: what the code costs when it had the cores to itself.
            "overhead_fastest_blocks": float(g.min() / r.min() - 1.0),
            # CPU time of this thread: blind to time spent descheduled by other processes.
            "overhead_cpu": float(np.median(np.array(per_block["guard_cpu"])
                                            / np.array(per_block["raw_cpu"]) - 1.0)),
            "raw_cpu_us": float(np.median(per_block["raw_cpu"])),
            "trajectories_identical": identical,
            # Other processes share these cores: a high load makes the numbers noisy.
            "load_average_1min": os.getloadavg()[0]}


def _count(names: Any) -> dict[str, int]:
    out: dict[str, int] = {}
    for n in names:
        out[n] = out.get(n, 0) + 1
    return out


def _rate(hits: int, n: int) -> float | None:
    return hits / n if n else None


def _events(trials: list[Trial], shots: list[WallShot], blowups: list[BlowupRun]
            ) -> list[tuple[str, set[str], set[str]]]:
    """Every labelled glitch as (expected detector, detectors within the window, same step)."""
    out = []
    for t in trials:
        out.append((t.expected, set().union(*map(set, t.window)), set(t.window[0])))
    for s in shots:
        if s.outcome in ("crossed", "stuck"):
            near = {d for i, ds in s.flagged.items() if s.entry_step - 1 <= i <= s.entry_step + 2
                    for d in ds}
            out.append(("tunnelling", near, set(s.flagged.get(s.entry_step, []))))
    for b in blowups:
        for i in b.glitch_steps:
            out.append(("instability", set(b.flagged.get(i, [])), set(b.flagged.get(i, []))))
    return out


def _step_flags(clean: list[dict[str, Any]], trials: list[Trial], shots: list[WallShot],
                blowups: list[BlowupRun]) -> tuple[dict[str, int], dict[str, int]]:
    """(steps each detector flagged in a glitch, steps it flagged on sound physics). Deep
    bounces and the sound-looking steps of blow-up runs are unlabelled and left out."""
    tp: dict[str, int] = {}
    fp: dict[str, int] = {}

    def add(into: dict[str, int], names: Any) -> None:
        for n in set(names):
            into[n] = into.get(n, 0) + 1

    for c in clean:
        for n, k in c["by_detector"].items():
            fp[n] = fp.get(n, 0) + k
    for t in trials:
        for names in t.window:
            add(tp, names)
        for f in t.clean_flags:
            add(fp, [v["detector"] for v in f["violations"]])
    for s in shots:
        for i, names in s.flagged.items():
            if s.outcome == "clean_bounce":
                add(fp, names)
            elif s.outcome != "deep_bounce":
                add(tp if s.entry_step - 1 <= i <= s.entry_step + 2 else fp, names)
    for b in blowups:
        for i in b.glitch_steps:
            add(tp, b.flagged.get(i, []))
    return tp, fp


def _fault_rates(ts: list[Trial]) -> dict[str, Any]:
    n = len(ts)
    firsts: dict[str, int] = {}
    for t in ts:
        key = t.first["detector"] if t.first else "none"
        firsts[key] = firsts.get(key, 0) + 1
    return {"n": n, "recall": _rate(sum(t.detected for t in ts), n),
            "same_step": _rate(sum(t.same_step for t in ts), n),
            "named": _rate(sum(t.named for t in ts), n),
            "expected_fired": _rate(sum(any(t.expected in w for w in t.window) for t in ts), n),
            "first_named": firsts}


def summarise(clean: list[dict[str, Any]], trials: list[Trial], sweep: list[Trial],
              shots: list[WallShot], blowups: list[BlowupRun],
              costs: list[dict[str, Any]]) -> dict[str, Any]:
    per_env: dict[str, dict[str, Any]] = {}
    for c in clean:
        e = per_env.setdefault(c["env"], {"random_steps": 0, "zero_steps": 0, "flagged": 0,
                                          "by_detector": {}, "pre_fault_steps": 0,
                                          "pre_fault_flagged": 0})
        e[f"{c['actions']}_steps"] += c["steps"]
        e["flagged"] += c["flagged_steps"]
        for n, k in c["by_detector"].items():
            e["by_detector"][n] = e["by_detector"].get(n, 0) + k
    for t in trials:
        per_env[t.env_id]["pre_fault_steps"] += t.clean_steps
        per_env[t.env_id]["pre_fault_flagged"] += len(t.clean_flags)
    kinds = {k: _fault_rates([t for t in trials if t.kind == k]) for k in KINDS}
    env_kind = {f"{t.env_id}/{t.kind}": None for t in trials}
    for key in env_kind:
        env_id, kind = key.split("/")
        env_kind[key] = _fault_rates([t for t in trials if t.env_id == env_id and t.kind == kind])
    events = _events(trials, shots, blowups)
    tp, fp = _step_flags(clean, trials, shots, blowups)
    detectors = {}
    for d in ("instability", "penetration", "tunnelling", "energy"):
        mine = [(w, s) for exp, w, s in events if exp == d]
        detectors[d] = {"events": len(mine), "recall": _rate(sum(d in w for w, _ in mine),
                                                             len(mine)),
                        "same_step": _rate(sum(d in s for _, s in mine), len(mine)),
                        "flagged_glitch_steps": tp.get(d, 0), "flagged_sound_steps": fp.get(d, 0),
                        "precision": _rate(tp.get(d, 0), tp.get(d, 0) + fp.get(d, 0))}
    wall: dict[str, dict[str, list[int]]] = {}
    for s in shots:
        cell = wall.setdefault(f"h={s.timestep:g} {s.integrator}", {})
        n_flag = cell.setdefault(s.outcome, [0, 0])
        n_flag[0] += 1
        n_flag[1] += bool(s.flagged)
    blow = {f"{b.env_id} x{b.factor:g}": {
        "steps": b.steps, "glitch_steps": len(b.glitch_steps),
        "flagged": sum(i in b.flagged for i in b.glitch_steps),
        "instability_first": sum(b.flagged.get(i, [""])[0] == "instability"
                                 for i in b.glitch_steps),
        "unlabelled_flags": sum(i not in b.glitch_kind for i in b.flagged),
        "unlabelled_first": _count(ds[0] for i, ds in b.flagged.items()
                                   if i not in b.glitch_kind)} for b in blowups}
    scales = sorted({t.scale for t in sweep}, reverse=True)
    return {"per_env": per_env, "faults_all": _fault_rates(trials), "faults_by_kind": kinds,
            "faults_by_env_kind": env_kind, "detectors": detectors, "thin_wall": wall,
            "blowups": blow, "overhead": {c["env"]: c for c in costs},
            "kick_sweep": {f"x{s:g}": _fault_rates([t for t in sweep if t.scale == s])
                           for s in scales}}


def acceptance(m: dict[str, Any]) -> dict[str, bool | None]:
    env = m["per_env"].values()
    rand, zero = sum(e["random_steps"] for e in env), sum(e["zero_steps"] for e in env)
    wall = [cell for cells in m["thin_wall"].values() for cell in cells.items()]
    over = m["overhead"]

    def ok(value: float | None, target: float, below: bool = False) -> bool | None:
        return None if value is None else (value <= target if below else value >= target)

    kinds = [k["recall"] for k in m["faults_by_kind"].values() if k["n"]]
    return {
        "clean_zero_violations": sum(e["flagged"] for e in env) == 0,
        "clean_steps_enough": rand >= 40_000 and zero >= 10_000,
        "recall_all_ge_99": ok(m["faults_all"]["recall"], 0.99),
        "recall_each_kind_ge_95": all(r is not None and r >= 0.95 for r in kinds),
        "same_step_ge_95": ok(m["faults_all"]["same_step"], 0.95),
        "named_ge_90": ok(m["faults_all"]["named"], 0.90),
        "every_crossing_flagged": all(f == n for o, (n, f) in wall if o in ("crossed", "stuck")),
        "no_clean_bounce_flagged": all(f == 0 for o, (_, f) in wall if o == "clean_bounce"),
        "overhead_humanoid_le_10": ok(over.get("Humanoid-v5", {}).get("overhead"), 0.10, True),
        "overhead_hopper_le_20": ok(over.get("Hopper-v5", {}).get("overhead"), 0.20, True),
    }


def _pct(x: float | None) -> str:
    return "   -  " if x is None else f"{100 * x:5.1f}%"


def print_table(result: dict[str, Any]) -> None:
    m = result["metrics"]
    print("\nclean running (false positives; pre-fault = the random steps of fault trials)")
    print(f"{'env':28s} {'random':>7s} {'zero':>6s} {'flagged':>7s} {'pre-fault':>9s} "
          f"{'flagged':>7s}  by detector")
    for env_id, e in m["per_env"].items():
        print(f"{env_id:28s} {e['random_steps']:7d} {e['zero_steps']:6d} {e['flagged']:7d} "
              f"{e['pre_fault_steps']:9d} {e['pre_fault_flagged']:7d}  {e['by_detector']}")
    print("\ninjected faults (window: the fault step + 2)")
    print(f"{'kind':28s} {'n':>5s} {'recall':>7s} {'same':>7s} {'named':>7s} {'exp.fired':>9s}"
          "  violations[0].detector")
    rows = [*m["faults_by_kind"].items(), ("ALL", m["faults_all"]),
            *m["faults_by_env_kind"].items(), *(("kick " + k, v) for k, v in
                                                 m["kick_sweep"].items())]
    for name, r in rows:
        if r["n"]:
            print(f"{name:28s} {r['n']:5d} {_pct(r['recall'])} {_pct(r['same_step'])} "
                  f"{_pct(r['named'])} {_pct(r['expected_fired']):>9s}  {r['first_named']}")
    print("\nper detector (recall over the glitches it should name; precision over labelled steps)")
    for d, r in m["detectors"].items():
        print(f"{d:12s} events {r['events']:5d} recall {_pct(r['recall'])} same-step "
              f"{_pct(r['same_step'])} precision {_pct(r['precision'])} "
              f"(flags: {r['flagged_glitch_steps']} glitch / {r['flagged_sound_steps']} sound)")
    print("\nthin wall [shots, flagged] by outcome")
    for cfg, cells in m["thin_wall"].items():
        print(f"  {cfg:22s} {cells}")
    print("\nlarge-timestep blow-ups")
    for name, b in m["blowups"].items():
        print(f"  {name:18s} {b}")
    print("\nguard overhead on env.step (median over interleaved blocks)")
    for env_id, c in m["overhead"].items():
        print(f"  {env_id:14s} raw {c['raw_us']:7.1f} us  guard {c['guard_us']:7.1f} us  "
              f"overhead {_pct(c['overhead'])} (p10-p90 {_pct(c['overhead_p10_p90'][0])} .. "
              f"{_pct(c['overhead_p10_p90'][1])}); cpu time {_pct(c['overhead_cpu'])}  "
              f"identical={c['trajectories_identical']}  "
              f"load {c['load_average_1min']:.1f}")
    print("\nacceptance")
    for k, v in result["acceptance"].items():
        print(f"  {k:28s} {'PASS' if v else ('n/a' if v is None else 'FAIL')}")
    fp = result["detectors"]
    print(f"\nwall clock {result['wall_clock_s']:.0f} s; detectors {fp['sha256']} (HEAD "
          f"{fp['git_head']}, uncommitted changes: {fp['uncommitted']}, "
          f"{len(fp['profiles'])} profiles)"
          + ("  CHANGED DURING THE RUN" if result["detectors_changed_during_run"] else ""))



def detectors_fingerprint() -> dict[str, Any]:
    """Which detectors and profiles were measured: they are read from disk while the suite
    runs (profiles at every guard construction), so a change mid-run must be visible."""
    import detectors

    root = Path(detectors.__file__).resolve().parent
    digest = hashlib.sha256()
    files = sorted(p for p in root.rglob("*")
                   if p.suffix in (".py", ".json") and "__pycache__" not in p.parts)
    for p in files:
        digest.update(str(p.relative_to(root)).encode() + b"\0" + p.read_bytes())

    def git(*args: str) -> str:
        done = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True,
                              check=False)
        return done.stdout.strip() if done.returncode == 0 else "?"

    return {"sha256": digest.hexdigest()[:16], "files": len(files),
            "profiles": sorted(p.stem for p in (root / "profiles").glob("*.json")),
            "git_head": git("rev-parse", "--short", "HEAD"),
            "uncommitted": git("status", "--porcelain", "--", ".") not in ("", "?")}


def run(plan: Plan, seed: int, log: Any) -> dict[str, Any]:
    started = time.perf_counter()
    before = detectors_fingerprint()
    # Profiles are read once, here: the guard would otherwise re-read them from disk at every
    # construction, and a profile edited mid-run would mix two versions in one result.
    cfg = {e: GuardConfig(profile=shipped_profile(e) or Profile(model=e)) for e in ENVS}

    def note(msg: str) -> None:
        print(f"[{time.perf_counter() - started:6.1f}s] {msg}", file=log, flush=True)

    clean = []
    for e, env_id in enumerate(ENVS):
        clean.append(clean_run(env_id, False, plan.random_steps, [seed, PART["clean_random"], e],
                               cfg[env_id]))
        clean.append(clean_run(env_id, True, plan.zero_steps, [seed, PART["clean_zero"], e],
                               cfg[env_id]))
        note(f"clean {env_id}: {clean[-2]['flagged_steps']}+{clean[-1]['flagged_steps']} flagged")
    trials: list[Trial] = []
    sweep: list[Trial] = []
    for e, env_id in enumerate(ENVS):
        probe = FaultInjector(gym.make(env_id))
        for k, kind in enumerate(KINDS):
            if probe.supports(kind):
                trials += run_trials(env_id, kind, plan.trials, plan.max_fault_step,
                                     [seed, PART["faults"], e, k], config=cfg[env_id])
        for s, scale in enumerate(plan.sweep_scales):
            sweep += run_trials(env_id, "kick", plan.sweep_trials, plan.max_fault_step,
                                [seed, PART["sweep"], e, s], scale, cfg[env_id])
        note(f"faults {env_id}: {sum(t.env_id == env_id for t in trials)} trials")
    shots: list[WallShot] = thin_wall_suite(
        list(plan.wall_speeds), list(WALL_TIMESTEPS), list(WALL_INTEGRATORS), plan.wall_shots,
        np.random.default_rng([seed, PART["wall"]]))
    note(f"thin wall: {len(shots)} shots")
    blowups: list[BlowupRun] = [
        blowup_run(env_id, f, plan.blowup_steps, [seed, PART["blowup"], i, j], cfg[env_id])
        for i, env_id in enumerate(plan.blowup_envs) for j, f in enumerate(plan.blowup_factors)]
    note(f"blow-ups: {sum(len(b.glitch_steps) for b in blowups)} glitch steps")
    costs = [overhead(env_id, plan.overhead_blocks, plan.overhead_block_steps,
                      [seed, PART["overhead"], i], cfg[env_id])
             for i, env_id in enumerate(plan.overhead_envs)]
    note("overhead done")
    metrics = summarise(clean, trials, sweep, shots, blowups, costs)
    after = detectors_fingerprint()
    if after["sha256"] != before["sha256"]:
        note("WARNING: detectors/ or its profiles changed during the run; results are mixed")
    return {"plan": asdict(plan), "seed": seed, "wall_clock_s": time.perf_counter() - started,
            "detectors": before, "detectors_changed_during_run": after != before,
            "metrics": metrics, "acceptance": acceptance(metrics), "clean": clean,
            "trials": [t.to_dict() for t in trials], "kick_sweep": [t.to_dict() for t in sweep],
            "thin_wall": [asdict(s) for s in shots], "blowups": [asdict(b) for b in blowups],
            "overhead": costs}


def _strict(value: Any) -> Any:
    """Plain JSON: a diverged run's NaN/Inf become strings ("nan") rather than invalid JSON."""
    if isinstance(value, dict):
        return {str(k): _strict(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_strict(v) for v in value]
    if isinstance(value, float | np.floating):
        return float(value) if np.isfinite(value) else repr(float(value))
    if isinstance(value, np.integer | np.bool_):
        return value.item()
    if value is None or isinstance(value, bool | int | str):
        return value
    return str(value)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="about a minute instead of ~15")
    parser.add_argument("--json", type=Path, help="write the full results here")
    parser.add_argument("--seed", type=int, default=1, help="base seed (not 0; default 1)")
    parser.add_argument("--overhead-only", action="store_true",
                        help="only the overhead measurement (to rerun it on a quiet machine)")
    args = parser.parse_args(argv)
    if args.seed == 0:
        parser.error("seed 0 is what the profiles are calibrated on; benchmark with another")
    plan = QUICK if args.quick else FULL
    if args.overhead_only:
        for i, env_id in enumerate(plan.overhead_envs):
            c = overhead(env_id, plan.overhead_blocks, plan.overhead_block_steps,
                         [args.seed, PART["overhead"], i],
                         GuardConfig(profile=shipped_profile(env_id) or Profile(model=env_id)))
            print(json.dumps(c))
        return 0
    result = run(plan, args.seed, sys.stderr)
    print_table(result)
    if args.json:
        args.json.write_text(json.dumps(_strict(result), indent=1, allow_nan=False) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

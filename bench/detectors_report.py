"""The detector benchmark's numbers: rates per env, fault kind and detector, the acceptance
checks, and the printed table (bench/detectors_bench.py gathers the raw results)."""

from __future__ import annotations

from typing import Any

from bench.fault_trials import Trial
from bench.faults import KINDS
from bench.scenes import BlowupRun, WallShot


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

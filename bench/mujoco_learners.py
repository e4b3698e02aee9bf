"""simguard's SAC and TD3 against Stable-Baselines3's, same hyperparameters (rl-zoo's MuJoCo
defaults), on MuJoCo continuous control.

Quality: `python bench/mujoco_learners.py quality --envs Hopper-v5 --seeds 0 1 2 --frames 50000
--jobs 3` trains each (implementation, algo, env, seed) in its own process (`--jobs` at once),
evaluates 10 deterministic episodes at the end, and appends one JSON line per run to
docs/learners_mujoco_runs.jsonl (a run already there is skipped, so an interrupted bench
resumes). `report` prints the table and writes docs/learners_mujoco.json. simguard's rows
record which update ran (`update`: service/learner/native's, or the Python one; rows without
the field predate the native update and ran Python); report shows native ones as
`ours-native`, and a rerun of a seed with the other update is a new run.

Speed: `python bench/mujoco_learners.py speed --segments 3 --segment-frames 1000` times short
alternating segments (ours, SB3, ours, SB3, ...) after learning has started, one process, so
load on the machine hits both alike: frames per second of wall time, and of this process's CPU
time (on a shared machine the wall figure moves with the others' load, the CPU one much less);
written into docs/learners_mujoco_speed.json (`--threads 2`: both sides on two torch threads,
docs/learners_mujoco_speed_2threads.json; `--defaults`: each side at its own default count,
docs/learners_mujoco_speed_defaults.json).

Both sides: the same torch thread count (one unless `--threads`; `--defaults`: each its own),
CPU, the guard off (SB3 has none), no storage shortcut for ours (a checkpoint and a block every
`block_size` frames, fsynced). The replay capacity equals the frames trained (nothing is
evicted, so it behaves as rl-zoo's 1e6).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

RUNS = ROOT / "docs" / "learners_mujoco_runs.jsonl"
REPORT = ROOT / "docs" / "learners_mujoco.json"
SPEED = ROOT / "docs" / "learners_mujoco_speed.json"
EVAL_EPISODES = 10
EVAL_SEED = 10_000

# rl-zoo hyperparams/sac.yml and td3.yml, MuJoCo defaults (HalfCheetah/Hopper/Walker...)
HP: dict[str, dict[str, Any]] = {
    "sac": dict(lr=3e-4, batch_size=256, tau=0.005, gamma=0.99, learning_starts=10_000,
                hidden=(256, 256)),
    "td3": dict(lr=1e-3, batch_size=256, tau=0.005, gamma=0.99, learning_starts=10_000,
                hidden=(400, 300), action_noise=0.1, policy_delay=2, target_noise=0.2,
                noise_clip=0.5),
}


def mujoco_version() -> str:
    import mujoco

    return str(mujoco.__version__)


def _threads(n: int = 1) -> None:
    import torch

    torch.set_num_threads(n)


def ours_config(algo: str, env_id: str, seed: int, capacity: int, guard: bool = False) -> Any:
    """simguard's run with the same hyperparameters; `guard`: the guard on with rollback (the
    default on_violation), to see what false alarms cost learning."""
    from service import RunConfig

    hp = HP[algo]
    extra = ({"action_noise": hp["action_noise"], "policy_delay": hp["policy_delay"],
              "target_noise": hp["target_noise"], "noise_clip": hp["noise_clip"]}
             if algo == "td3" else {})
    block = 1_000
    return RunConfig(env_id=env_id, seed=seed, algo=algo, guard=guard, lr=hp["lr"],
                     batch_size=hp["batch_size"], tau=hp["tau"], gamma=hp["gamma"],
                     learning_starts=hp["learning_starts"], hidden_sizes=hp["hidden"],
                     replay_capacity=max(2 * block, -(-capacity // block) * block),
                     block_size=block, train_every=1, gradient_steps=1, **extra)


def sb3_model(algo: str, env_id: str, seed: int, capacity: int) -> Any:
    import gymnasium as gym
    from stable_baselines3 import SAC, TD3
    from stable_baselines3.common.noise import NormalActionNoise

    hp = HP[algo]
    env = gym.make(env_id)
    common = dict(learning_rate=hp["lr"], buffer_size=capacity, batch_size=hp["batch_size"],
                  tau=hp["tau"], gamma=hp["gamma"], learning_starts=hp["learning_starts"],
                  train_freq=1, gradient_steps=1, seed=seed, device="cpu", verbose=0,
                  policy_kwargs={"net_arch": list(hp["hidden"])})
    if algo == "sac":
        return SAC("MlpPolicy", env, ent_coef="auto", **common)
    n = env.action_space.shape[0]
    noise = NormalActionNoise(np.zeros(n), hp["action_noise"] * np.ones(n))
    return TD3("MlpPolicy", env, action_noise=noise, policy_delay=hp["policy_delay"],
               target_policy_noise=hp["target_noise"], target_noise_clip=hp["noise_clip"],
               **common)


def evaluate(env_id: str, policy: Any, episodes: int = EVAL_EPISODES) -> list[float]:
    """Returns of `episodes` episodes of `policy`, env seeds EVAL_SEED + i."""
    import gymnasium as gym

    env = gym.make(env_id)
    out = []
    for i in range(episodes):
        obs, _ = env.reset(seed=EVAL_SEED + i)
        total, done = 0.0, False
        while not done:
            obs, r, term, trunc, _ = env.step(policy(obs))
            total += float(r)
            done = term or trunc
        out.append(total)
    env.close()
    return out


def one_run(impl: str, algo: str, env_id: str, seed: int, frames: int) -> dict[str, Any]:
    _threads()
    if impl == "sb3":
        model = sb3_model(algo, env_id, seed, frames)
        t0 = time.perf_counter()
        model.learn(frames)
        seconds = time.perf_counter() - t0
        returns = evaluate(env_id, lambda o: model.predict(o, deterministic=True)[0])
    else:
        from service import Run

        with tempfile.TemporaryDirectory() as d:
            run = Run.create(ours_config(algo, env_id, seed, frames,
                                         guard=impl == "ours-guarded"), d)
            t0 = time.perf_counter()
            run.step(frames)
            seconds = time.perf_counter() - t0
            learner, gens = run.learner, run.gens
            returns = evaluate(env_id, lambda o: learner.to_env(
                learner.act(np.asarray(o, np.float32), 0, gens.explore, explore=False)))
            guard = {"violations": len(run.violations()), "restores": len(run.restores())}
            update = learner.update_impl().name
            run.close()
    return {"impl": impl, "algo": algo, "env": env_id, "seed": seed, "frames": frames,
            "train_seconds": seconds, "fps": frames / seconds,
            "eval_mean": float(np.mean(returns)), "eval_returns": returns,
            "load_avg": os.getloadavg(), "mujoco": mujoco_version(),
            **(guard if impl == "ours-guarded" else {}),
            **({} if impl == "sb3" else {"update": update})}


def _label(impl: str, update: str) -> str:
    """simguard's rows by the update they ran: `ours` (Python, every run before the native
    one existed) or `ours-native` (service/learner/native)."""
    return impl if impl == "sb3" or update == "python" else f"{impl}-{update}"


def _done() -> set[tuple[str, str, str, int, int]]:
    if not RUNS.exists():
        return set()
    rows = [json.loads(line) for line in RUNS.read_text().splitlines() if line.strip()]
    return {(_label(r["impl"], r.get("update", "python")), r["algo"], r["env"], r["seed"],
             r["frames"]) for r in rows}


def quality(args: argparse.Namespace) -> None:
    todo = [(impl, algo, env, seed, args.frames) for env in args.envs for algo in args.algos
            for seed in args.seeds for impl in args.impls]
    from service.learner import native

    update = "python" if isinstance(native.load(), str) else "native"
    done = _done()
    todo = [t for t in todo if (_label(t[0], update), *t[1:]) not in done]
    running: list[subprocess.Popen[bytes]] = []
    while todo or running:
        while todo and len(running) < args.jobs:
            impl, algo, env, seed, frames = todo.pop(0)
            cmd = [sys.executable, __file__, "one", impl, algo, env, str(seed), str(frames)]
            running.append(subprocess.Popen(cmd))
            print("started", impl, algo, env, seed, flush=True)
        time.sleep(2)
        for p in [p for p in running if p.poll() is not None]:
            running.remove(p)
            if p.returncode:
                print("FAILED", p.args, p.returncode, flush=True)
    report(args)


def report(_args: argparse.Namespace) -> None:
    rows = [json.loads(line) for line in RUNS.read_text().splitlines() if line.strip()]
    groups: dict[tuple[str, str, int], dict[str, list[dict[str, Any]]]] = {}
    for r in rows:
        groups.setdefault((r["env"], r["algo"], r["frames"]), {}).setdefault(
            _label(r["impl"], r.get("update", "python")), []).append(r)
    out = []
    print(f"{'env':<16}{'algo':<6}{'frames':>8}  {'impl':<21}{'seeds':>6}{'eval mean':>11}"
          f"{'min':>9}{'max':>9}{'fps':>8}  verdict")
    for (env, algo, frames), by in sorted(groups.items()):
        sb3_means = [r["eval_mean"] for r in by.get("sb3", [])]
        for impl in ("ours", "ours-native", "ours-guarded", "ours-guarded-native", "sb3"):
            rs = by.get(impl, [])
            if not rs:
                continue
            means = [r["eval_mean"] for r in rs]
            verdict = ""
            if impl in ("ours", "ours-native") and sb3_means:
                verdict = ("within/above SB3's spread" if statistics.mean(means) >= min(sb3_means)
                           else "below SB3's spread")
            # a guarded run against the unguarded runs of the same update
            unguarded = [r["eval_mean"] for r in by.get(impl.replace("-guarded", ""), [])]
            if impl.startswith("ours-guarded") and unguarded:
                verdict = ("within/above unguarded spread"
                           if statistics.mean(means) >= min(unguarded)
                           else "below unguarded spread")
                verdict += (f" ({sum(r['violations'] for r in rs)} violations, "
                            f"{sum(r['restores'] for r in rs)} restores)")
            row = {"env": env, "algo": algo, "frames": frames, "impl": impl,
                   "seeds": [r["seed"] for r in rs], "eval_means": means,
                   "mean": statistics.mean(means), "min": min(means), "max": max(means),
                   "fps": statistics.mean(r["fps"] for r in rs),
                   "load_avg": [r["load_avg"] for r in rs], "verdict": verdict}
            out.append(row)
            print(f"{env:<16}{algo:<6}{frames:>8}  {impl:<21}{len(rs):>6}{row['mean']:>11.1f}"
                  f"{row['min']:>9.1f}{row['max']:>9.1f}{row['fps']:>8.1f}  {verdict}")
    REPORT.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {REPORT.relative_to(ROOT)}")


@contextmanager
def past_learning_starts(algo: str, env_id: str, threads: int, frames: int
                         ) -> Iterator[tuple[Any, Any]]:
    """A simguard Run and SB3's model, seed 0, each past learning_starts (the fill untimed),
    with replay room for `frames` more: what the speed segments alternate between."""
    from service import Run

    warm = HP[algo]["learning_starts"] + 200
    capacity = warm + frames + 1_000
    with tempfile.TemporaryDirectory() as d:
        run = Run.create(ours_config(algo, env_id, 0, capacity), d, torch_threads=threads)
        try:
            run.step(warm)
            model = sb3_model(algo, env_id, 0, capacity)
            model.learn(warm)
            yield run, model
        finally:
            run.close()


def speed(args: argparse.Namespace) -> None:
    """Alternating segments after learning starts: both learners first fill learning_starts
    frames (untimed), then each segment times `segment_frames` training frames. Both sides
    run `--threads` torch threads (1: the Python API's default; 2: what the daemon's and
    `simguard train`'s automatic count gives a lone SAC or TD3 run on two or more cores, and
    on this 2-core machine torch's own default, one per core, which SB3 gets unless told
    otherwise). `--defaults`: each side at its own default instead, set before each of its
    segments: SB3 at the count torch started this process with, simguard at its automatic
    count (service/torch_threads.AutoThreads, as a lone run's worker has it)."""
    import torch

    from service.torch_threads import AutoThreads, thread_budget, usable_cpus

    torch_default = torch.get_num_threads()  # before anything here sets it
    if not args.defaults:
        _threads(args.threads)
    results: dict[str, dict[str, list[float]]] = {}
    backends: dict[str, str] = {}  # simguard's update: native or python (service/learner/native)
    counts: dict[str, dict[str, int]] = {}
    for algo in args.algos:
        results[algo] = {"ours": [], "sb3": [], "ours_cpu": [], "sb3_cpu": []}
        with past_learning_starts(algo, args.env, args.threads,
                                  args.segments * args.segment_frames) as (run, model):
            ours_threads = sb3_threads = args.threads
            if args.defaults:
                auto = AutoThreads(None, thread_budget(usable_cpus(), 1))
                auto.fit(run.learner.update_impl().name)
                ours_threads, sb3_threads = auto.threads, torch_default
            counts[algo] = {"ours": ours_threads, "sb3": sb3_threads}
            n, r = args.segment_frames, results[algo]
            for _ in range(args.segments):
                torch.set_num_threads(ours_threads)
                t0, c0 = time.perf_counter(), time.process_time()
                run.step(n)
                r["ours"].append(n / (time.perf_counter() - t0))
                r["ours_cpu"].append(n / (time.process_time() - c0))
                torch.set_num_threads(sb3_threads)
                t0, c0 = time.perf_counter(), time.process_time()
                model.learn(n, reset_num_timesteps=False)
                r["sb3"].append(n / (time.perf_counter() - t0))
                r["sb3_cpu"].append(n / (time.process_time() - c0))
            backends[algo] = run.learner.update_impl().name
    out = {"env": args.env, "segment_frames": args.segment_frames, "segments": args.segments,
           "torch_threads": "defaults" if args.defaults else args.threads,
           "load_avg": os.getloadavg(), "algos": {}}
    print(f"{'algo':<6}{'threads':>9}{'ours fps':>10}{'sb3 fps':>10}{'ratio':>8}{'ours cpu':>10}"
          f"{'sb3 cpu':>10}{'ratio':>8}   (medians; fps of wall time, then of CPU time; "
          f"threads: ours/SB3's; load {out['load_avg']})")
    for algo, r in results.items():
        o, s = statistics.median(r["ours"]), statistics.median(r["sb3"])
        oc, sc = statistics.median(r["ours_cpu"]), statistics.median(r["sb3_cpu"])
        out["algos"][algo] = {**r, "ours_update": backends[algo], "threads": counts[algo],
                              "ours_median": o, "sb3_median": s, "ratio": o / s,
                              "ours_cpu_median": oc, "sb3_cpu_median": sc, "cpu_ratio": oc / sc}
        t = f"{counts[algo]['ours']}/{counts[algo]['sb3']}"
        print(f"{algo:<6}{t:>9}{o:>10.1f}{s:>10.1f}{o / s:>8.2f}{oc:>10.1f}{sc:>10.1f}"
              f"{oc / sc:>8.2f}")
    suffix = ("_defaults" if args.defaults
              else "" if args.threads == 1 else f"_{args.threads}threads")
    path = SPEED.with_name(f"{SPEED.stem}{suffix}{SPEED.suffix}")
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {path.relative_to(ROOT)}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    q = sub.add_parser("quality")
    q.add_argument("--envs", nargs="+", default=["Hopper-v5"])
    q.add_argument("--algos", nargs="+", default=["sac", "td3"], choices=sorted(HP))
    q.add_argument("--impls", nargs="+", default=["ours", "sb3"],
                   choices=["ours", "ours-guarded", "sb3"])
    q.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    q.add_argument("--frames", type=int, default=50_000)
    q.add_argument("--jobs", type=int, default=3)
    sub.add_parser("report")
    s = sub.add_parser("speed")
    s.add_argument("--env", default="Hopper-v5")
    s.add_argument("--algos", nargs="+", default=["sac", "td3"], choices=sorted(HP))
    s.add_argument("--segments", type=int, default=3)
    s.add_argument("--segment-frames", type=int, default=1_000)
    s.add_argument("--threads", type=int, default=1)
    s.add_argument("--defaults", action="store_true",
                   help="each side at its own default thread count (overrides --threads)")
    o = sub.add_parser("one")
    o.add_argument("impl")
    o.add_argument("algo")
    o.add_argument("env")
    o.add_argument("seed", type=int)
    o.add_argument("frames", type=int)
    args = p.parse_args()
    if args.cmd == "one":
        row = one_run(args.impl, args.algo, args.env, args.seed, args.frames)
        with RUNS.open("a") as f:  # one short write per run: lines of parallel runs stay whole
            f.write(json.dumps(row) + "\n")
        print(json.dumps({k: v for k, v in row.items() if k != "eval_returns"}), flush=True)
    else:
        {"quality": quality, "report": report, "speed": speed}[args.cmd](args)


if __name__ == "__main__":
    main()

"""`simguard train | runs | restore`: flags built from RunConfig's fields, a progress line."""

from __future__ import annotations

import argparse
import json
import sys
import time
import types
import typing
from pathlib import Path
from typing import Any

from service.config import RunConfig

SKIP = {"env_id", "env_kwargs"}
GUARD_HELP = {
    "guard_profile": "a profile JSON file, or the profile inline as a JSON object "
                     "(detectors.Profile's fields); read once, when the run is created",
    "guard_detectors": "the detectors to run, e.g. instability,penetration (default: all)",
    "calibrate_steps": "calibrate the guard on this many steps of the run's env first "
                       "(0: no; else >= 10)",
}


def _flag_type(annotation: Any) -> tuple[Any, Any]:
    """(argparse type, choices) for a RunConfig field annotation."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin is typing.Literal:
        return str, list(args)
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        if inner == [bool]:
            return _on_off, None
        return _flag_type(inner[0])
    if origin is tuple:
        return _int_list, None
    if annotation is bool:
        return _on_off, None
    return annotation, None


def _on_off(text: str) -> bool:
    if text not in ("on", "off"):
        raise argparse.ArgumentTypeError(f"expected on or off, got {text!r}")
    return text == "on"


def _int_list(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected sizes like 128,128, got {text!r}") from None


def path_or_json(text: str) -> str | dict[str, Any]:
    """`--guard-profile`: a JSON object when it starts with `{`, else a file path."""
    if not text.lstrip().startswith("{"):
        return text
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"not a JSON object: {exc}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object, got {text!r}")
    return value


def name_list(text: str) -> tuple[str, ...]:
    return tuple(x.strip() for x in text.split(",") if x.strip())


def add_config_flags(p: argparse.ArgumentParser) -> None:
    special: dict[str, Any] = {"guard_profile": path_or_json, "guard_detectors": name_list}
    for name, info in RunConfig.model_fields.items():
        if name in SKIP:
            continue
        kind, choices = (special[name], None) if name in special else _flag_type(info.annotation)
        p.add_argument("--" + name.replace("_", "-"), dest=name, type=kind, choices=choices,
                       default=None, help=GUARD_HELP.get(name, f"default: {info.default}"))


def config_from(args: argparse.Namespace) -> RunConfig:
    given = {k: getattr(args, k) for k in RunConfig.model_fields
             if k not in SKIP and getattr(args, k, None) is not None}
    return RunConfig(env_id=args.env_id, **given)


def _progress(run: Any, done: int, total: int, t0: float, final: bool) -> None:
    width = 24
    filled = int(width * done / max(total, 1))
    fps = done / max(time.perf_counter() - t0, 1e-9)
    ret = "-" if run.last_return is None else f"{run.last_return:.1f}"
    line = (f"[{'#' * filled}{'.' * (width - filled)}] frame {run.frame} ({done}/{total}) "
            f"{fps:,.0f} fps  return {ret}  violations {run.session_violations}  "
            f"restores {run.session_restores}")
    if sys.stderr.isatty():
        print("\r" + line, end="\n" if final else "", file=sys.stderr, flush=True)
    else:
        print(line, file=sys.stderr, flush=True)


def cmd_train(args: argparse.Namespace) -> int:
    from service.run import Run

    if args.frames < 0:
        raise ValueError(f"--frames must be >= 0, got {args.frames}")
    if args.resume:
        run = Run.open(Path(args.data_dir), args.resume, torch_threads=args.threads)
    else:
        run = Run.create(config_from(args), Path(args.data_dir), torch_threads=args.threads)
    print(f"run {run.id} ({run.config.env_id}) in {args.data_dir}", flush=True)
    chunk = max(1, min(args.frames // 50, run.config.block_size) or 1)
    t0 = time.perf_counter()
    done = 0
    with run:
        while done < args.frames:
            n = min(chunk, args.frames - done)
            run.step(n)
            done += n
            if sys.stderr.isatty() or done % (chunk * 10) == 0 or done == args.frames:
                _progress(run, done, args.frames, t0, done == args.frames)
        print(f"run {run.id}: frame {run.frame}, checkpoints {len(run.checkpoints())}, "
              f"violations {len(run.violations())}, restores {len(run.restores())}")
    return 0


def cmd_runs(args: argparse.Namespace) -> int:
    from service.views import list_runs

    rows = list_runs(Path(args.data_dir))
    head = ("run", "env", "frame", "status", "checkpoints", "oldest", "violations", "restores")
    table = [head, *[tuple(str(x) for x in r) for r in rows]]
    widths = [max(len(r[i]) for r in table) for i in range(len(head))]
    for r in table:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)))
    return 0


def cmd_restore(args: argparse.Namespace) -> int:
    from service.run import Run

    with Run.open(Path(args.data_dir), args.run) as run:
        r = run.restore(args.frame, mode=args.mode)
        print(f"restored run {run.id} to frame {r.frame_after} ({r.mode}"
              + (f", checkpoint {r.checkpoint_frame}" if r.checkpoint_frame is not None
                 else f", case {r.case}")
              + f"): {r.frames_discarded} frames discarded, {r.quarantined} quarantined, "
              f"weights {r.weights_source}, {r.seconds * 1000:.1f} ms")
    return 0


def add_subcommands(sub: Any) -> None:
    p = sub.add_parser("train", help="train a DQN-family agent with the physics guard")
    p.add_argument("env_id", help="gymnasium env id, e.g. CartPole-v1 or Hopper-v5")
    p.add_argument("--frames", type=int, required=True)
    p.add_argument("--data-dir", required=True)
    p.add_argument("--resume", metavar="RUN", help="continue this run instead of a new one")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    add_config_flags(p)
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("runs", help="list the runs of a data directory")
    p.add_argument("--data-dir", required=True)
    p.set_defaults(func=cmd_runs)

    p = sub.add_parser("restore", help="restore a run to before a frame")
    p.add_argument("run")
    p.add_argument("--frame", type=int, required=True)
    p.add_argument("--mode", choices=["exact", "paper"], default=None,
                   help="default: the run's restore_mode")
    p.add_argument("--data-dir", required=True)
    p.set_defaults(func=cmd_restore)

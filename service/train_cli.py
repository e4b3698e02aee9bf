"""`simguard train | runs | restore`: flags built from RunConfig's fields (over a --config
file), a progress line. Heavy modules are imported by the command that needs them."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import types
import typing
from pathlib import Path
from typing import TYPE_CHECKING, Any

from service.config_file import read_mapping
from service.data_lock import DataLock, holds_data_dir
from service.errors import InvalidValue
from service.storage.location import StoreLocation
from service.torch_threads import AutoThreads, thread_budget, usable_cpus

if TYPE_CHECKING:
    from service.config import RunConfig

SKIP = {"env_id"}  # the positional argument
FLAG_HELP = {
    "guard_profile": "a profile JSON file, or the profile inline as a JSON object "
                     "(detectors.Profile's fields); read once, when the run is created",
    "guard_detectors": "the detectors to run, e.g. instability,penetration (default: all)",
    "calibrate_steps": "calibrate the guard on this many steps of the run's env first "
                       "(0: no; else >= 10)",
    "env_kwargs": 'the env\'s keyword arguments as a JSON object, e.g. \'{"random_start_fraction": '
                  '0.5}\' (replaces the --config file\'s)',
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


def json_object(text: str) -> dict[str, Any]:
    """`--env-kwargs`: a JSON object."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"not JSON ({exc}): {text!r}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object, got {text!r}")
    return value


def name_list(text: str) -> tuple[str, ...]:
    return tuple(x.strip() for x in text.split(",") if x.strip())


def add_config_flags(p: argparse.ArgumentParser) -> None:
    from service.config import RunConfig

    special: dict[str, Any] = {"guard_profile": path_or_json, "guard_detectors": name_list,
                               "env_kwargs": json_object}
    for name, info in RunConfig.model_fields.items():
        if name in SKIP:
            continue
        kind, choices = (special[name], None) if name in special else _flag_type(info.annotation)
        p.add_argument("--" + name.replace("_", "-"), dest=name, type=kind, choices=choices,
                       default=None, help=FLAG_HELP.get(name, f"default: {info.default}"))


def read_config_file(path: Path) -> dict[str, Any]:
    """A run's config file: RunConfig's fields as a JSON (.json) or YAML object."""
    return read_mapping(path, "RunConfig's fields")


def config_from(args: argparse.Namespace) -> RunConfig:
    """The --config file's fields (if any), each replaced by the flag that gives it."""
    from service.config import RunConfig

    fields: dict[str, Any] = {} if args.config is None else read_config_file(args.config)
    fields.update({k: getattr(args, k) for k in RunConfig.model_fields
                   if k not in SKIP and getattr(args, k, None) is not None})
    if args.env_id is not None:
        fields["env_id"] = args.env_id
    if "env_id" not in fields:
        raise InvalidValue("env_id", None, "give the env id (the first argument) or a --config "
                           "file that has env_id")
    return RunConfig(**fields)


def _progress(run: Any, done: int, total: int, t0: float, final: bool, threads: int) -> None:
    width = 24
    filled = int(width * done / max(total, 1))
    fps = done / max(time.perf_counter() - t0, 1e-9)
    ret = "-" if run.last_return is None else f"{run.last_return:.1f}"
    line = (f"[{'#' * filled}{'.' * (width - filled)}] frame {run.frame} ({done}/{total}) "
            f"{fps:,.0f} fps  return {ret}  violations {run.session_violations}  "
            f"restores {run.session_restores}  threads {threads}")
    if sys.stderr.isatty():
        print("\r" + line, end="\n" if final else "", file=sys.stderr, flush=True)
    else:
        print(line, file=sys.stderr, flush=True)


def existing_data_dir(args: argparse.Namespace) -> Path:
    """`--data-dir` of a command that reads runs: told at once (before any heavy import) when
    it does not exist."""
    data_dir = Path(args.data_dir)
    if not data_dir.is_dir():
        raise InvalidValue("data_dir", str(data_dir), "no such directory")
    return data_dir


def existing_store(args: argparse.Namespace) -> StoreLocation:
    """The store a command reads: the embedded one in `--data-dir`, or with `--database` the
    cluster store (the data directory then holds only the command's lock)."""
    return StoreLocation(existing_data_dir(args), args.database)


def add_database_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--database", default=os.environ.get("SIMGUARD_DATABASE") or None,
                   metavar="URL", help="postgresql://...: the cluster store (default "
                   "$SIMGUARD_DATABASE, else the embedded store in --data-dir)")


def cmd_train(args: argparse.Namespace) -> int:
    """The flags and the config file are checked before the data directory is touched: a bad
    value leaves nothing behind."""
    if args.frames < 0:
        raise InvalidValue("frames", args.frames, "must be >= 0")
    if args.threads is not None and args.threads < 1:
        raise InvalidValue("threads", args.threads, "must be >= 1 (or left out: automatic)")
    if args.resume:
        existing_data_dir(args)
    config = None if args.resume else config_from(args)
    with DataLock.acquire(Path(args.data_dir), "simguard train", create=config is not None):
        return _train(args, config)


def _train(args: argparse.Namespace, config: RunConfig | None) -> int:
    from service.run import Run

    threads = AutoThreads(args.threads, thread_budget(usable_cpus(), 1))
    if config is None:
        run = Run.open(existing_store(args), args.resume, torch_threads=threads.threads)
    else:
        store = StoreLocation(Path(args.data_dir), args.database)
        run = Run.create(config, store, torch_threads=threads.threads)
    print(f"run {run.id} ({run.config.env_id}) in {args.data_dir}", flush=True)
    chunk = max(1, min(args.frames // 50, run.config.block_size) or 1)
    t0 = time.perf_counter()
    done = 0
    with run:
        while done < args.frames:
            n = min(chunk, args.frames - done)
            run.step(n)
            threads.fit(run.learner.update_impl().name)
            done += n
            if sys.stderr.isatty() or done % (chunk * 10) == 0 or done == args.frames:
                _progress(run, done, args.frames, t0, done == args.frames, threads.threads)
        print(f"run {run.id}: frame {run.frame}, checkpoints {len(run.checkpoints())}, "
              f"violations {len(run.violations())}, restores {len(run.restores())}")
    return 0


def cmd_runs(args: argparse.Namespace) -> int:
    from service.runs_table import list_runs, table

    store = existing_store(args)
    rows = list_runs(store)
    if not rows:
        print(f"no runs in {store.describe()}", file=sys.stderr)
        return 0
    print(table(rows))
    return 0


@holds_data_dir("simguard restore", create=lambda args: False)
def cmd_restore(args: argparse.Namespace) -> int:
    from service.daemon.offline import restore_report

    r = restore_report(existing_store(args), args.run, args.frame, args.mode)
    print(f"restored run {args.run} to frame {r['frame_after']} ({r['mode']}"
          + (f", checkpoint {r['checkpoint_frame']}" if r["checkpoint_frame"] is not None
             else f", case {r['case']}")
          + f"): {r['frames_discarded']} frames discarded, {r['quarantined']} quarantined, "
          f"weights {r['weights_source']}, {r['seconds'] * 1000:.1f} ms")
    return 0


def add_subcommands(sub: Any, config_flags: bool = True) -> None:
    """train, runs and restore; `config_flags=False` leaves out train's RunConfig flags, whose
    import costs seconds (a parser for another command needs none)."""
    p = sub.add_parser("train", help="train a DQN-family agent with the physics guard")
    p.add_argument("env_id", nargs="?", default=None,
                   help="gymnasium env id, e.g. CartPole-v1 or Hopper-v5 (default: the "
                        "--config file's env_id)")
    p.add_argument("--frames", type=int, required=True)
    p.add_argument("--data-dir", required=True)
    p.add_argument("--config", type=Path, metavar="FILE",
                   help="a run's config: RunConfig's fields as JSON (.json) or YAML; the flags "
                        "below override its values")
    p.add_argument("--resume", metavar="RUN", help="continue this run instead of a new one")
    p.add_argument("--threads", type=int, default=None,
                   help="torch threads (default: automatic, two for SAC's and TD3's native "
                   "update on two or more cores, else one)")
    add_database_flag(p)
    if config_flags:
        add_config_flags(p)
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("runs", help="list the runs of a data directory")
    p.add_argument("--data-dir", required=True)
    add_database_flag(p)
    p.set_defaults(func=cmd_runs)

    p = sub.add_parser("restore", help="restore a run to before a frame")
    p.add_argument("run")
    p.add_argument("--frame", type=int, required=True)
    p.add_argument("--mode", choices=["exact", "paper"], default=None,
                   help="default: the run's restore_mode")
    p.add_argument("--data-dir", required=True)
    add_database_flag(p)
    p.set_defaults(func=cmd_restore)

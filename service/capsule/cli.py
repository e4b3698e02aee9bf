"""`simguard capsule RUN VIOLATION_ID`: re-simulate a violation's stored capsule and verify that
it reproduces every stored state bit for bit; `--render` draws it (service/capsule/render.py).
`simguard capsule --file F` does the same for a capsule file (`simguard scan --capsules`
writes them), on a fresh env of the id the file names.

Exit status 0: identical; 1: a mismatch (the first is printed); 2: an error (a missing or
corrupt capsule, named with its path)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from service.errors import InvalidValue
from service.train_cli import add_database_flag, existing_store


def cmd_capsule(args: argparse.Namespace) -> int:
    if args.render is not None:
        # before mujoco is imported: its GL backend is chosen then (software EGL headless)
        os.environ.setdefault("MUJOCO_GL", "egl")
        from service.capsule.render import check_output

        check_output(Path(args.render))  # before the replay: a bad flag is told at once
    if args.file is not None:
        return _capsule_file(args)
    if args.run is None or args.violation_id is None or args.data_dir is None:
        raise InvalidValue("run", args.run, "give RUN VIOLATION_ID --data-dir D, or --file F")
    from service.capsule.replay import load, replay

    stored = load(existing_store(args), args.run, args.violation_id)
    report = replay(stored)
    print(report.line())
    if args.render is not None:
        from service.capsule.render import render_to

        written = render_to(stored, Path(args.render))
        print(f"rendered {stored.capsule.steps + 1} frames to {written}")
    return 0 if report.mismatch is None else 1


def _capsule_file(args: argparse.Namespace) -> int:
    if args.run is not None or args.violation_id is not None:
        raise InvalidValue("file", str(args.file), "give either --file or RUN VIOLATION_ID")
    from service.capsule.replay import replay_file

    done = replay_file(Path(args.file))
    print(done.line)
    if args.render is not None:
        from service.capsule.render import write_frames

        written = write_frames(done.capsule, done.model, Path(args.render))
        print(f"rendered {done.capsule.steps + 1} frames to {written}")
    return 0 if done.mismatch is None else 1


def add_command(sub: Any) -> None:
    p = sub.add_parser("capsule", help="re-simulate a violation's capsule and verify it")
    p.add_argument("run", nargs="?")
    p.add_argument("violation_id", type=int, nargs="?")
    p.add_argument("--data-dir", type=Path, help="the run's data directory")
    p.add_argument("--file", type=Path, metavar="F",
                   help="a capsule file (simguard scan --capsules) instead of a run's")
    add_database_flag(p)
    p.add_argument("--render", metavar="OUT", help="also render it: OUT.gif or OUT.mp4 (an "
                   "animation) or a directory (one PNG a state); needs the render extra and "
                   "a GL backend")
    p.set_defaults(func=cmd_capsule)

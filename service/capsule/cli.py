"""`simguard capsule RUN VIOLATION_ID`: re-simulate a violation's stored capsule and verify that
it reproduces every stored state bit for bit; `--render` draws it (service/capsule/render.py).

Exit status 0: identical; 1: a mismatch (the first is printed); 2: an error (a missing or
corrupt capsule, named with its path)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from service.train_cli import add_database_flag, existing_store


def cmd_capsule(args: argparse.Namespace) -> int:
    if args.render is not None:
        # before mujoco is imported: its GL backend is chosen then (software EGL headless)
        os.environ.setdefault("MUJOCO_GL", "egl")
        from service.capsule.render import check_output

        check_output(Path(args.render))  # before the replay: a bad flag is told at once
    from service.capsule.replay import load, replay

    stored = load(existing_store(args), args.run, args.violation_id)
    report = replay(stored)
    print(report.line())
    if args.render is not None:
        from service.capsule.render import render_to

        written = render_to(stored, Path(args.render))
        print(f"rendered {stored.capsule.steps + 1} frames to {written}")
    return 0 if report.mismatch is None else 1


def add_command(sub: Any) -> None:
    p = sub.add_parser("capsule", help="re-simulate a violation's capsule and verify it")
    p.add_argument("run")
    p.add_argument("violation_id", type=int)
    p.add_argument("--data-dir", required=True, type=Path)
    add_database_flag(p)
    p.add_argument("--render", metavar="OUT", help="also render it: OUT.gif or OUT.mp4 (an "
                   "animation) or a directory (one PNG a state); needs the render extra and "
                   "a GL backend")
    p.set_defaults(func=cmd_capsule)

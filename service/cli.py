"""The `simguard` command line. Each subcommand parses its flags and calls one function."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from pydantic import ValidationError

from service.errors import SimguardError
from service.serve_cli import add_commands as add_serve_commands
from service.train_cli import add_subcommands, name_list


def _cmd_scan(args: argparse.Namespace) -> int:
    from detectors import Profile
    from service.guard_profile import detector_selection, read_profile_file
    from service.scan import scan

    profile = None
    if args.profile is not None:
        profile = Profile(**read_profile_file(args.profile, "--profile"))
    detectors = None
    if args.detectors is not None:
        detectors = detector_selection(args.detectors, "--detectors")
    report = scan(args.env_id, args.steps, seed=args.seed, zero_actions=args.zero_actions,
                  profile=profile, detectors=detectors)
    print(report.table())
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="simguard", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("scan", help="run the physics guard over an environment")
    p.add_argument("env_id", help="gymnasium env id, e.g. Hopper-v5")
    p.add_argument("--steps", type=int, default=5000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--zero-actions", action="store_true", help="step with zero actions")
    p.add_argument("--profile", metavar="PATH",
                   help="a profile JSON file (default: the shipped one, else the model's)")
    p.add_argument("--detectors", type=name_list, metavar="A,B",
                   help="the detectors to run (default: all)")
    p.set_defaults(func=_cmd_scan)
    add_subcommands(sub)
    add_serve_commands(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except (ValueError, TypeError, SimguardError, ValidationError) as exc:
        print(f"simguard {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

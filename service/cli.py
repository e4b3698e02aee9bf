"""The `simguard` command line. Each subcommand parses its flags and calls one function.

Start-up stays light: a command imports what it needs when it runs, and only `train` builds
its flags from RunConfig (whose import loads mujoco and gymnasium). Errors are one line each,
naming the field and the value, exit status 2."""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from pydantic import ValidationError

from service.audit.cli import add_command as add_audit_command
from service.capsule.cli import add_command as add_capsule_command
from service.errors import SimguardError
from service.serve_cli import add_commands as add_serve_commands
from service.train_cli import add_subcommands, name_list

FIELD_IN_MESSAGE = re.compile(r"\b([a-z_][a-z0-9_]*)=")
BOUNDS = {"greater_than_equal": (">=", "ge"), "greater_than": (">", "gt"),
          "less_than_equal": ("<=", "le"), "less_than": ("<", "lt")}


class Parser(argparse.ArgumentParser):
    """A bad flag value is one line (the usage of `train` alone is 30 lines): see --help."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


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
                  profile=profile, detectors=detectors, capsule_dir=args.capsules)
    print(report.table())
    return 0


def build_parser(train_flags: bool = True) -> argparse.ArgumentParser:
    """The whole command line; `train_flags=False` leaves out train's RunConfig flags (and
    their import) for a command that is not `train`."""
    parser = Parser(prog="simguard", description=__doc__.splitlines()[0])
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
    p.add_argument("--capsules", type=Path, metavar="DIR",
                   help="write each violation's capsule (the 30 steps before it, 10 after) to "
                        "DIR; `simguard capsule --file` replays and renders one")
    p.set_defaults(func=_cmd_scan)
    add_subcommands(sub, config_flags=train_flags)
    add_serve_commands(sub)
    add_audit_command(sub)
    add_capsule_command(sub)
    return parser


def command_of(argv: Sequence[str]) -> str | None:
    """The subcommand named in argv (the first word that is not an option)."""
    return next((a for a in argv if not a.startswith("-")), None)


def _bound(kind: str, ctx: dict[str, Any]) -> str | None:
    if kind in BOUNDS:
        op, key = BOUNDS[kind]
        return f"must be {op} {ctx[key]}"
    return None


def _reason(error: dict[str, Any], model: str) -> str:
    kind, msg, ctx = error["type"], str(error["msg"]), error.get("ctx") or {}
    bound = _bound(kind, ctx)
    if bound is not None:
        return bound
    if kind == "extra_forbidden":
        return f"not a field of {model}"
    if kind == "missing":
        return "required"
    msg = msg.removeprefix("Value error, ")
    for prefix in ("Input should be ", "String should "):
        if msg.startswith(prefix):
            return "must " + ("be " if prefix.startswith("Input") else "") + msg[len(prefix):]
    return msg[:1].lower() + msg[1:]


def validation_lines(exc: ValidationError) -> list[str]:
    """One line per bad field: `field: reason, got value` (a value that fits no member of a
    union is one line listing what it should be)."""
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for e in exc.errors():
        loc = tuple(e["loc"])
        union_member = len(loc) >= 2 and isinstance(loc[-1], str) and \
            str(e["type"]).endswith("_type")
        groups.setdefault(loc[:-1] if union_member else loc, []).append(e)
    lines = []
    for loc, errors in groups.items():
        cause = (errors[0].get("ctx") or {}).get("error")
        if isinstance(cause, SimguardError):  # a validator of ours named field and value
            lines.append(str(cause))
            continue
        reasons = list(dict.fromkeys(_reason(e, exc.title) for e in errors))
        reason = reasons[0] + "".join(" or " + r.removeprefix("must be ") for r in reasons[1:])
        if not loc:  # a check across fields: its message names them with their values
            lines.append(reason if FIELD_IN_MESSAGE.search(reason) else f"{exc.title}: {reason}")
            continue
        field = ".".join(str(p) for p in loc)
        lines.append(f"{field}: {reason}, got {errors[0].get('input')!r}")
    return lines


def error_lines(exc: Exception) -> list[str]:
    if isinstance(exc, ValidationError):
        return validation_lines(exc)
    return [" ".join(str(exc).split())]


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(train_flags=command_of(argv) == "train")
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except (ValueError, TypeError, SimguardError, ValidationError) as exc:
        for line in error_lines(exc):
            print(f"simguard {args.command}: error: {line}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

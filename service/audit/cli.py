"""`simguard audit RUN`: re-simulate a run's stored history, check it with the current
detectors, and optionally roll back or repair (service/audit/check.py, service/audit/act.py).

The command owns the data directory while it runs (no daemon may hold it); a run the daemon
knows keeps its curve and frame in step after a rollback, as `simguard restore` does."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from service.data_lock import holds_data_dir
from service.train_cli import add_database_flag, existing_store, name_list, path_or_json

if TYPE_CHECKING:
    from service.audit.check import AuditReport


def summary(report: AuditReport) -> list[str]:
    """The human-readable lines of an audit."""
    r = report
    lines = [f"audit of run {r.run_id} ({r.env_id}) from frame {r.from_frame}: "
             f"{r.frames_resimulated} of {r.frames_stored} stored frames re-simulated in "
             f"{r.seconds:.1f} s ({r.fps:.0f} frames/s), {r.episodes} episodes from their "
             f"reset, {r.checkpoints_verified} checkpoints' physics verified, "
             f"{r.dead_ends} dead ends the run stored"]
    if r.cannot:
        lines.append(f"cannot re-simulate everything: {r.cannot}")
    for reason, n in sorted(r.frames_skipped.items()):
        lines.append(f"not re-simulated: {n} frames ({reason})")
    d = r.divergence
    lines.append("divergence: none (every re-simulated value equals the stored one bit for "
                 "bit)" if d is None else
                 f"divergence at frame {d.frame}, field {d.field}: stored {d.stored!r}, "
                 f"re-simulated {d.resimulated!r} (nothing after it is claimed)")
    lines.append(f"detectors: {', '.join(r.detectors)} (profile: {r.profile_source})")
    by = r.by_detector()
    seen = len(r.violations) - len(r.new_violations)
    if not by:
        lines.append(f"violations the run never saw: none ({seen} it saw)")
    else:
        lines.append(f"violations the run never saw: {len(r.new_violations)} ({seen} it saw), "
                     f"first at frame {r.first_new_frame}")
        for name, frames in by.items():
            shown = ", ".join(map(str, frames[:20])) + (" ..." if len(frames) > 20 else "")
            lines.append(f"  {name}: {len(frames)} frames: {shown}")
    lines.append(_done(r.action, r.result))
    return lines


def _done(action: str, result: dict[str, Any] | None) -> str:
    if action == "none":
        return "done: nothing (audit only)"
    if result is None:
        return f"done: no {action} (nothing the run never saw)"
    if action == "rollback":
        return (f"done: rolled back to checkpoint {result['checkpoint_frame']} (exact), "
                f"{result['frames_discarded']} frames discarded, {result['quarantined']} "
                f"quarantined")
    return (f"done: repaired {len(result['rewritten'])} transitions in the replay memory as "
            f"dead ends ({len(result['not_held'])} no longer held), weights kept, "
            f"{len(result['checkpoints_dropped'])} checkpoints dropped")


@holds_data_dir("simguard audit", create=lambda args: False)
def cmd_audit(args: argparse.Namespace) -> int:
    from service.audit.check import report_json
    from service.audit.jobs import audit_report
    from service.audit.options import AuditOptions

    store = existing_store(args)
    action = "rollback" if args.rollback else "repair" if args.repair else "none"
    options = AuditOptions(from_frame=args.from_frame, profile=args.profile,
                           detectors=args.detectors, action=action)
    progress = None
    if sys.stderr.isatty() and not args.json:
        def progress(done: int, total: int) -> None:
            print(f"\raudit: {done}/{total} frames", end="", file=sys.stderr, flush=True)
    report = audit_report(store, args.run, options, progress)
    if progress is not None:
        print(file=sys.stderr)
    if args.json:
        print(report_json(report))
    else:
        print("\n".join(summary(report)))
    return 0 if report.divergence is None else 1


def add_command(sub: Any) -> None:
    p = sub.add_parser("audit", help="re-simulate a run's stored history and check it")
    p.add_argument("run")
    p.add_argument("--from", dest="from_frame", type=int, default=0, metavar="F",
                   help="audit the stored frames from F on (default 0)")
    p.add_argument("--profile", type=path_or_json, metavar="P",
                   help="a profile JSON file or inline JSON (default: the run's profile, or "
                        "the shipped one when its guard was off)")
    p.add_argument("--detectors", type=name_list, metavar="A,B",
                   help="the detectors to run (default: the run's, else all)")
    act = p.add_mutually_exclusive_group()
    act.add_argument("--rollback", action="store_true",
                     help="restore (exact) to the newest checkpoint before the first "
                          "violation the run never saw")
    act.add_argument("--repair", action="store_true",
                     help="rewrite the glitched transitions still in the replay memory as "
                          "dead ends, keep the weights")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--data-dir", required=True, type=Path)
    add_database_flag(p)
    p.set_defaults(func=cmd_audit)

"""Acting on an audit (service/audit/check.py): nothing, a rollback or a repair, on an open Run.

- rollback: an exact restore (Run.restore) to the newest checkpoint at or before the first
  violation the run never saw; everything learned from it on is gone, the glitches discarded
  are quarantined and the violations recorded (`audit rollback`).
- repair: the glitched transitions the replay memory still holds become dead ends (reward 0,
  terminated; Run.repair), the weights are kept and training goes on; violations recorded
  (`audit repair`).

A divergence stops both: the audit cannot vouch for a history it could not reproduce.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, replace
from pathlib import Path

from detectors import Violation
from service.audit.check import AuditReport, FoundViolation, audit
from service.audit.options import AuditOptions
from service.errors import Conflict, InvalidFrame
from service.records import Transition
from service.run import Run
from service.storage.location import StoreLocation
from service.torch_threads import DEFAULT_TORCH_THREADS


def _violations(found: list[FoundViolation]) -> dict[int, tuple[Violation, ...]]:
    out: dict[int, list[Violation]] = {}
    for v in found:
        out.setdefault(v.frame, []).append(Violation(v.detector, v.frame, v.severity,
                                                     v.message))
    return {f: tuple(vs) for f, vs in sorted(out.items())}


def rollback(run: Run, report: AuditReport) -> dict[str, object] | None:
    first = report.first_new_frame
    if first is None:
        return None
    if first < run.oldest_restorable_frame():  # before anything is recorded
        raise InvalidFrame(first, f"is the first violation the run never saw, older than "
                                  f"Storage retains; the oldest restorable frame is "
                                  f"{run.oldest_restorable_frame()}",
                           oldest=run.oldest_restorable_frame(), newest=run.frame)
    glitches = _violations(report.new_violations)
    pending: list[Transition] = []
    for frame in [*[f for f in glitches if f != first], first]:
        t = run.transition_at(frame)
        if t is None:
            continue
        pending.insert(0, replace(t, violations=glitches[frame]))  # kept apart, quarantined
        run.record_violations(frame, t.episode, glitches[frame], "audit rollback")
    if pending and pending[0].frame != first:
        pending = []  # the restore names pending[0]'s findings, the newest recorded, its cause
    restore = run.restore(first, mode="exact", reason="audit", pending=tuple(pending))
    return asdict(restore)


def repair(run: Run, report: AuditReport) -> dict[str, object] | None:
    if not report.new_violations:
        return None
    return asdict(run.repair(_violations(report.new_violations)))


def audit_and_act(run: Run, options: AuditOptions,
                  progress: Callable[[int, int], None] | None = None) -> AuditReport:
    """Audit the run's durable history, then do what `options.action` says."""
    if run.frame not in run.storage.checkpoints:
        run.commit_checkpoint("audit")  # the audit reads what is durable: make now durable
    report = audit(run.storage, run.config, options, progress)
    report.action = options.action
    if options.action == "none":
        return report
    if report.divergence is not None:
        raise Conflict(f"action={options.action!r}: the audit diverged at frame "
                       f"{report.divergence.frame} ({report.divergence.field}), so it cannot "
                       f"vouch for the history it would act on")
    report.result = rollback(run, report) if options.action == "rollback" \
        else repair(run, report)
    return report


def audit_stored_run(data_dir: StoreLocation | Path, run_id: str, options: AuditOptions,
                     progress: Callable[[int, int], None] | None = None,
                     torch_threads: int = DEFAULT_TORCH_THREADS) -> AuditReport:
    """Open the run (no other process may have it), audit, act, close."""
    with Run.open(data_dir, run_id, torch_threads=torch_threads) as run:
        return audit_and_act(run, options, progress)

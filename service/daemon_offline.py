"""Operations on a run that has no worker, done in the daemon's process: a restore in place
and a delete. The daemon holds the run (no worker may start it) while one runs."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

from service.errors import NotFound
from service.worker_state import Registry


def restore_offline(data_dir: Path, registry: Registry, run_id: str, frame: int,
                    mode: str | None, torch_threads: int) -> dict[str, Any]:
    from service.run import Run

    with Run.open(data_dir, run_id, torch_threads=torch_threads) as run:
        report = asdict(run.restore(frame, mode=mode))
    registry.truncate_samples(run_id, report["frame_after"])
    rec = registry.get(run_id)
    registry.set_status(run_id, {**rec.status, "frame": report["frame_after"]})
    return report


def delete_offline(data_dir: Path, registry: Registry, run_id: str) -> int:
    """Remove the run's rows and files, then forget it; the bytes freed."""
    from service.storage.delete import delete_run

    try:
        freed = delete_run(data_dir, run_id)
    except NotFound:  # the store has no such run (a delete a crash cut short): forget it
        freed = 0
    registry.delete(run_id)
    return freed

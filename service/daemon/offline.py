"""Operations on a run that has no worker: a restore in place and a delete, done in the
daemon's process (the daemon holds the run: no worker may start it while one runs), and
`simguard restore`, which keeps the daemon's records in step when no daemon runs."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

from service.daemon.registry import Registry
from service.errors import NotFound
from service.storage.location import StoreLocation, as_location
from service.torch_threads import DEFAULT_TORCH_THREADS


def restore_offline(data_dir: StoreLocation | Path, registry: Registry, run_id: str, frame: int,
                    mode: str | None, torch_threads: int) -> dict[str, Any]:
    from service.run import Run

    with Run.open(data_dir, run_id, torch_threads=torch_threads) as run:
        report = asdict(run.restore(frame, mode=mode))
    registry.truncate_samples(run_id, report["frame_after"])
    rec = registry.get(run_id)
    registry.set_status(run_id, {**rec.status, "frame": report["frame_after"]})
    return report


def restore_report(data_dir: StoreLocation | Path, run_id: str, frame: int,
                   mode: str | None) -> dict[str, Any]:
    """`simguard restore` (the caller holds the data directory's lock, so no daemon runs): a
    run the daemon has is restored as the daemon would (its curve and frame follow), any
    other run in its store alone."""
    from service.errors import RunNotFound
    from service.run import Run

    if as_location(data_dir).daemon_exists():
        registry = Registry(data_dir)
        try:
            registry.require(run_id)
            return restore_offline(data_dir, registry, run_id, frame, mode,
                                   DEFAULT_TORCH_THREADS)
        except RunNotFound:
            pass
        finally:
            registry.close()
    with Run.open(data_dir, run_id, torch_threads=DEFAULT_TORCH_THREADS) as run:
        return asdict(run.restore(frame, mode=mode))


def delete_offline(data_dir: StoreLocation | Path, registry: Registry, run_id: str) -> int:
    """Remove the run's rows and files, then forget it; the bytes freed."""
    from service.storage.delete import delete_run

    try:
        freed = delete_run(data_dir, run_id)
    except NotFound:  # the store has no such run (a delete a crash cut short): forget it
        freed = 0
    registry.delete(run_id)
    return freed

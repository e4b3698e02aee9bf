"""Re-simulating a stored capsule: from its first state with its actions, on a fresh env of
the run's config; every state must come back bit for bit."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from detectors.capsule import Capsule, Mismatch, resimulate
from service.config import RunConfig
from service.envs import replay_env
from service.errors import InvalidValue, RunNotFound
from service.storage import queries
from service.storage.blobs import BlobStore, FileBlobs, PostgresBlobs
from service.storage.capsules import CapsuleRow, capsule_row, read_capsule
from service.storage.location import StoreLocation, as_location


@dataclass(frozen=True)
class StoredCapsule:
    run_id: str
    config: RunConfig
    row: CapsuleRow
    capsule: Capsule
    name: str  # the blob's, as messages name it


@dataclass(frozen=True)
class ReplayReport:
    run_id: str
    violation_id: int
    env_id: str
    first_frame: int
    frame: int
    steps: int
    complete: bool
    mismatch: Mismatch | None  # None: every state reproduced bit for bit

    def line(self) -> str:
        head = (f"capsule of violation {self.violation_id} (run {self.run_id}, {self.env_id}): "
                f"frames {self.first_frame}..{self.first_frame + self.steps - 1}, violating "
                f"step {self.frame}, {'complete' if self.complete else 'ended early'}")
        if self.mismatch is None:
            return f"{head}; re-simulated: all {self.steps} states identical bit for bit"
        return f"{head}; re-simulated: first mismatch at {self.mismatch}"


def load(where: StoreLocation | str | Path, run_id: str, violation_id: int) -> StoredCapsule:
    """A run's stored capsule of one violation, its blob verified (CorruptFile naming it)."""
    where = as_location(where)
    db = where.store_rows()
    try:
        found = queries.run_row(db, run_id)
        if found is None:
            raise RunNotFound(run_id)
        row = capsule_row(db, run_id, violation_id)
        blobs: BlobStore = (PostgresBlobs(db, run_id, where.describe()) if where.clustered
                            else FileBlobs(where.run_dir(run_id)))
        return StoredCapsule(run_id, RunConfig.model_validate_json(found[1]), row,
                             read_capsule(blobs, row), blobs.name(row.file.path))
    finally:
        db.close()


def replay(stored: StoredCapsule) -> ReplayReport:
    env = replay_env(stored.config)
    try:
        mismatch = resimulate(env, stored.capsule)
    finally:
        env.close()
    c = stored.capsule
    return ReplayReport(stored.run_id, stored.row.violation_id, stored.config.env_id,
                        c.first_frame, c.frame, c.steps, c.complete, mismatch)


@dataclass(frozen=True)
class FileReplay:
    """A capsule file re-simulated: what to print, the first mismatch (None: identical), and
    the capsule and model to render it with."""

    line: str
    mismatch: Mismatch | None
    capsule: Capsule
    model: Any


def replay_file(path: Path) -> FileReplay:
    """A capsule file re-simulated on a fresh env of the id it names (CorruptFile naming the
    path if it is not a capsule file)."""
    import gymnasium as gym

    import scenes
    from service.storage.capsule_file import decode_capsule

    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InvalidValue("file", str(path), f"cannot be read: {exc.strerror}") from exc
    capsule = decode_capsule(data, str(path))
    if not capsule.env_id:
        raise InvalidValue("file", str(path), "names no env id to re-simulate on")
    scenes.register_envs()
    env = gym.make(capsule.env_id)
    try:
        mismatch = resimulate(env, capsule)
        model = env.unwrapped.model
    finally:
        env.close()
    head = (f"capsule {path.name} ({capsule.env_id}): frames {capsule.first_frame}.."
            f"{capsule.first_frame + capsule.steps - 1}, violating step {capsule.frame}, "
            f"{'complete' if capsule.complete else 'ended early'}")
    line = (f"{head}; re-simulated: all {capsule.steps} states identical bit for bit"
            if mismatch is None else f"{head}; re-simulated: first mismatch at {mismatch}")
    return FileReplay(line, mismatch, capsule, model)

"""Re-simulating a stored capsule: from its first state with its actions, on a fresh env of
the run's config; every state must come back bit for bit."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from detectors.capsule import Capsule, Mismatch, resimulate
from service.config import RunConfig
from service.envs import replay_env
from service.errors import RunNotFound
from service.storage.capsules import CapsuleRow, capsule_row, read_capsule
from service.storage.db import DB_NAME, connect


@dataclass(frozen=True)
class StoredCapsule:
    run_id: str
    config: RunConfig
    row: CapsuleRow
    capsule: Capsule
    path: Path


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


def load(data_dir: Path, run_id: str, violation_id: int) -> StoredCapsule:
    """A run's stored capsule of one violation, its file verified (CorruptFile naming it)."""
    conn = connect(data_dir / DB_NAME)
    try:
        found = conn.execute("SELECT config FROM runs WHERE id=?", (run_id,)).fetchone()
        if found is None:
            raise RunNotFound(run_id)
        row = capsule_row(conn, run_id, violation_id)
    finally:
        conn.close()
    root = data_dir / "runs" / run_id
    return StoredCapsule(run_id, RunConfig.model_validate_json(found[0]), row,
                         read_capsule(root, row), root / row.file.path)


def replay(stored: StoredCapsule) -> ReplayReport:
    env = replay_env(stored.config)
    try:
        mismatch = resimulate(env, stored.capsule)
    finally:
        env.close()
    c = stored.capsule
    return ReplayReport(stored.run_id, stored.row.violation_id, stored.config.env_id,
                        c.first_frame, c.frame, c.steps, c.complete, mismatch)

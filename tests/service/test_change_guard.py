"""Run.change_guard: a run trained unguarded is guarded from now on, its learning untouched."""

from __future__ import annotations

from pathlib import Path

import pytest

from service import Run, RunConfig
from service.errors import InvalidValue


def _config(**overrides: object) -> RunConfig:
    base: dict[str, object] = dict(
        env_id="simguard/ThinWall-v0", seed=2, hidden_sizes=(16,), batch_size=16,
        replay_capacity=1000, block_size=100, learning_starts=100, train_every=4,
        target_update_every=100, epsilon_decay_frames=2000, guard=False)
    base.update(overrides)
    return RunConfig(**base)  # type: ignore[arg-type]


def test_switching_the_guard_on_late(tmp_path: Path) -> None:
    run = Run.create(_config(), tmp_path)
    try:
        run.step(800)
        assert run.guard is None and run.violations() == []
        before = run.digest()
        run.change_guard(guard=True, on_violation="rollback")
        assert run.digest() == before  # nothing learned changed
        assert run.guard is not None and run.config.guard is True
        assert run.config.guard_profile is not None  # resolved, as at creation
        run.step(3000)  # ThinWall's exploration meets the wall a few times in that
        found = run.violations()
        assert found and min(v.frame for v in found) >= 800
        assert {v.action for v in found} == {"rollback"}
        run_id = run.id
    finally:
        run.close()
    reopened = Run.open(tmp_path, run_id)
    try:
        assert reopened.guard is not None and reopened.config.guard is True
    finally:
        reopened.close()


def test_change_guard_refuses_what_is_not_the_guard(tmp_path: Path) -> None:
    run = Run.create(_config(), tmp_path)
    try:
        with pytest.raises(InvalidValue, match=r"lr=0\.1: change_guard changes only"):
            run.change_guard(lr=0.1)
        assert run.config.lr != 0.1
    finally:
        run.close()

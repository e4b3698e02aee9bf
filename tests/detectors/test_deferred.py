"""Deferred detection's library side: a guard with inline=False records each step, and a
RecordChecker built on an identical env finds, in another process, exactly what the guard
finds inline."""

from __future__ import annotations

import pickle
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from detectors import GuardConfig, GuardRecord, PhysicsGuard
from scenes import THINWALL_ID, register_envs


def _make(name: str) -> gym.Env:
    if name == THINWALL_ID:
        register_envs()
    return gym.make(name)


def _fault(data: Any, step: int) -> None:
    if step % 41 == 17:
        data.qvel[:] += 15.0
    if step % 59 == 29:
        data.qpos[1] -= 0.4


@pytest.mark.parametrize("name", ["Hopper-v5", THINWALL_ID])
def test_records_checked_elsewhere_give_the_inline_findings(name: str) -> None:
    inline = PhysicsGuard(_make(name))
    deferred = PhysicsGuard(_make(name), GuardConfig(inline=False))
    checker = PhysicsGuard(_make(name)).checker()  # an identical env's suite: as a process would
    actions = inline.action_space
    actions.seed(4)
    records: list[bytes] = []
    expected: list[list[tuple[str, int, str]]] = []
    for g in (inline, deferred):
        _, info = g.reset(seed=9)
        if g is deferred:
            assert "violations" not in info
            records.append(pickle.dumps(info["guard_record"]))
    for step in range(400):
        action = actions.sample()
        for g in (inline, deferred):
            _fault(g.unwrapped.data, step)
            _, _, term, trunc, info = g.step(action)
            if g is inline:
                expected.append([(v.detector, v.frame, v.message) for v in info["violations"]])
            else:
                assert "violations" not in info  # a deferred guard never claims clean
                record = info["guard_record"]
                assert isinstance(record, GuardRecord) and record.snapshot.frame == step
                records.append(pickle.dumps(record))
        if term or trunc:
            for g in (inline, deferred):
                _, info = g.reset(seed=step)
                if g is deferred:
                    records.append(pickle.dumps(info["guard_record"]))
    found = [[(v.detector, v.frame, v.message) for v in checker.check(pickle.loads(r))]
             for r in records]
    found = [f for f, r in zip(found, records, strict=True) if pickle.loads(r).action is not None]
    assert found == expected
    assert sum(bool(f) for f in expected) >= 8  # the faults were found, not only clean steps


def test_a_deferred_guard_runs_no_detector_and_the_checker_finds_the_fault() -> None:
    deferred = PhysicsGuard(gym.make("Hopper-v5"), GuardConfig(inline=False))
    checker = deferred.checker()
    _, info = deferred.reset(seed=0)
    checker.check(info["guard_record"])
    deferred.unwrapped.data.qvel[:] = np.nan  # MuJoCo resets the state and counts a warning
    *_, info = deferred.step(deferred.action_space.sample())
    assert deferred.counts == {}  # nothing ran inline
    assert info["guard_record"].snapshot.warning_counts.any()
    assert [v.detector for v in checker.check(info["guard_record"])] == ["instability"]

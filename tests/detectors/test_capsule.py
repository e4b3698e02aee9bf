"""Violation capsules on real MuJoCo: the window around a violation replays bit for bit."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import scenes
from detectors import GuardConfig, PhysicsGuard, Violation
from detectors.capsule import CAPSULE_AFTER, CAPSULE_BEFORE, CAPSULE_STATE, resimulate
from scenes.thinwall import WALL_X

FLAG_AT = 40  # the frame the test detector flags


def _flag_at(frame: int) -> Any:
    """A real extra detector of the guard that flags one frame."""
    def detector(prev: Any, cur: Any, action: Any) -> list[Violation]:
        return [Violation("test_flag", frame, 2.0, "flagged")] if cur.frame == frame else []
    return detector


def _run(env_id: str, steps: int, native: bool = True, seed: int = 0,
         **config: int) -> tuple[PhysicsGuard, list[Violation], dict[int, np.ndarray]]:
    # random actions topple the robot: the test needs one episode
    config = GuardConfig(extra=(_flag_at(FLAG_AT),), native=native,
                         **{"capsule_before": CAPSULE_BEFORE, "capsule_after": CAPSULE_AFTER,
                            **config})
    guard = PhysicsGuard(gym.make(env_id, terminate_when_unhealthy=False), config)
    guard.reset(seed=seed)
    rng = np.random.default_rng(seed)
    space = guard.action_space
    found: list[Violation] = []
    after: dict[int, np.ndarray] = {}  # the state after each step, read by the test itself
    m, d = guard.unwrapped.model, guard.unwrapped.data
    for _ in range(steps):
        frame = guard.frame
        _, _, term, trunc, info = guard.step(rng.uniform(space.low, space.high))
        state = np.empty(mujoco.mj_stateSize(m, CAPSULE_STATE))
        mujoco.mj_getState(m, d, state, CAPSULE_STATE)
        after[frame] = state
        found += info["violations"]
        assert not (term or trunc)
    return guard, found, after


@pytest.mark.parametrize(("env_id", "native"), [("Hopper-v5", True), ("Hopper-v5", False),
                                                ("Ant-v5", True)])
def test_capsule_window_and_bit_identical_resimulation(env_id: str, native: bool) -> None:
    guard, found, after = _run(env_id, FLAG_AT + 15, native=native)
    (v,) = [f for f in found if f.detector == "test_flag"]
    c = guard.capsule(v)
    assert c.complete and c.frame == FLAG_AT and c.at == 30 and c.after == 10
    assert c.first_frame == FLAG_AT - 30 and c.states.shape[0] == 42
    assert c.violations == (v,)
    # states[i] is the state after the step of frame first_frame + i - 1
    for i in range(1, c.steps + 1):
        assert np.array_equal(c.states[i], after[c.first_frame + i - 1])
    assert resimulate(gym.make(env_id), c) is None


def test_one_ulp_off_is_reported_at_its_step_and_element() -> None:
    guard, found, _ = _run("Hopper-v5", FLAG_AT + 11)
    c = guard.capsule(found[0])
    states = c.states.copy()
    states[7, 2] = np.nextafter(states[7, 2], np.inf)  # QPOS[1] after step 6
    bad = resimulate(gym.make("Hopper-v5"), replace(c, states=states))
    assert bad is not None and bad.step == 6 and bad.frame == c.first_frame + 6
    assert bad.name == "QPOS[1]" and bad.stored == states[7, 2] and bad.replayed == c.states[7, 2]


def test_thinwall_crossing_capsule_shows_both_sides_and_replays() -> None:
    scenes.register_envs()
    guard = PhysicsGuard(gym.make(scenes.THINWALL_ID),
                         GuardConfig(capsule_before=CAPSULE_BEFORE, capsule_after=CAPSULE_AFTER))
    for seed in range(20):
        guard.reset(seed=seed)
        for _ in range(100):
            _, _, term, trunc, info = guard.step(1)  # ram the wall
            hits = [v for v in info["violations"] if v.detector == "tunnelling"]
            if hits or term or trunc:
                break
        if hits:
            break
    assert hits, "no seed in 20 tunnelled"
    for _ in range(10):
        _, _, term, trunc, _ = guard.step(1)
        if term or trunc:
            break
    guard.reset(seed=99)  # ends the capsule if the episode ended first
    c = guard.capsule(hits[0])
    assert c.violations[0] is hits[0]
    x = c.states[:, 1]  # QPOS[0] follows TIME
    assert x[0] < WALL_X < x[-1]
    assert x[c.at] < WALL_X < x[c.at + 1]  # the violating step crossed
    assert resimulate(gym.make(scenes.THINWALL_ID), c) is None


def test_a_reset_ends_an_open_capsule_incomplete() -> None:
    guard, found, _ = _run("Hopper-v5", FLAG_AT + 3)
    assert guard.capsule(found[0]).complete is False  # still collecting
    guard.reset(seed=1)
    (c,) = guard.take_capsules()
    assert not c.complete and c.after == 2
    assert guard.take_capsules() == []
    assert resimulate(gym.make("Hopper-v5"), c) is None


def test_short_pre_window_after_reset_and_zero_disables() -> None:
    guard, found, _ = _run("Hopper-v5", FLAG_AT + 11, capsule_before=5, capsule_after=0)
    c = guard.capsule(found[0])
    assert c.steps == 6 and c.at == 5 and c.complete
    off, found, _ = _run("Hopper-v5", FLAG_AT + 1, capsule_before=0, capsule_after=0)
    assert off.ring is None
    with pytest.raises(LookupError, match="keeps no capsules"):
        off.capsule(found[0])
    with pytest.raises(ValueError, match="capsule_after must be an int >= 0, got -1"):
        GuardConfig(capsule_after=-1)


@pytest.mark.parametrize("native", [True, False])
def test_a_late_finding_gets_the_window_the_inline_guard_cuts(native: bool) -> None:
    """Deferred detection: findings come `lag` steps late, checked from the guard's records;
    `late_capsule` cuts the same window (states, actions, violating step) from the ring as the
    inline guard on the identical env and actions, across episode resets."""
    scenes.register_envs()
    lag = 25
    window = {"capsule_before": CAPSULE_BEFORE, "capsule_after": CAPSULE_AFTER, "native": native}
    inline = PhysicsGuard(gym.make(scenes.THINWALL_ID), GuardConfig(**window))
    late = PhysicsGuard(gym.make(scenes.THINWALL_ID),
                        GuardConfig(inline=False, capsule_lag=lag, **window))
    checker = late.checker()
    rng = np.random.default_rng(5)
    pending: list[tuple[int, Any]] = []
    made = 0
    for episode in range(30):  # frames run on across episodes, as in a Run
        inline.reset(seed=episode)
        _, late_info = late.reset(seed=episode)
        pending.append((late.frame, late_info["guard_record"]))
        for _ in range(120):
            action = int(rng.integers(0, inline.action_space.n))
            *_, term, trunc, _ = inline.step(action)
            frame = late.frame
            *_, late_info = late.step(action)
            pending.append((frame, late_info["guard_record"]))
            while pending and pending[0][0] <= late.frame - lag:  # arrives `lag` steps late
                _, record = pending.pop(0)
                found = checker.check(record)
                if found:
                    made += late.late_capsule(tuple(found))
            if term or trunc:
                break
    assert made >= 5, made  # some windows reach across a reset, some came in after one
    inline.end_capsules()
    late.end_capsules()
    mine = {c.frame: c for c in late.take_capsules()}
    theirs = {c.frame: c for c in inline.take_capsules()}
    assert mine and set(mine) <= set(theirs)
    for frame, c in mine.items():
        ref = theirs[frame]
        assert (c.at, c.steps, c.complete) == (ref.at, ref.steps, ref.complete), frame
        assert np.array_equal(c.states, ref.states) and np.array_equal(c.actions, ref.actions)
        assert [v.message for v in c.violations] == [v.message for v in ref.violations]
        assert resimulate(gym.make(scenes.THINWALL_ID), c) is None


def test_a_finding_later_than_the_ring_gets_no_capsule() -> None:
    guard, found, _ = _run("Hopper-v5", FLAG_AT + 1, capsule_before=5, capsule_after=2)
    assert guard.ring is not None and len(guard.ring.states) == 7
    _, _, _, _, _ = guard.step(np.zeros(guard.action_space.shape))
    assert guard.late_capsule(tuple(found))  # one step late: still in the ring
    for _ in range(8):
        guard.step(np.zeros(guard.action_space.shape))
    assert not guard.late_capsule(tuple(found))  # gone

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

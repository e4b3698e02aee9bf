import gymnasium as gym
import numpy as np
import pytest

import scenes
import scenes.thinwall
from detectors import PhysicsGuard, shipped_profile


@pytest.fixture(autouse=True)
def _registered():
    scenes.register_envs()


def _episode(policy, seed: int, guard: bool = True):
    env = gym.make(scenes.THINWALL_ID)
    env = PhysicsGuard(env) if guard else env
    obs, _ = env.reset(seed=seed)
    crossings, flagged, total = [], [], 0.0
    for _ in range(100):
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        total += reward
        if info["crossed"]:
            crossings.append(info["crossed"])
        flagged += [v.detector for v in info.get("violations", [])]
        if terminated or truncated:
            break
    return crossings, info["reached_goal"], flagged, total


WAYPOINTS = np.array([(0.3, 0.95), (0.7, 0.95), (0.9, 0.0)])


def _around(obs, state):
    """Steer through waypoints around the wall's end: push toward the waypoint, braking."""
    pos, vel = obs[:2], obs[2:] * scenes.thinwall.TOP_SPEED
    if state["leg"] < 2 and np.linalg.norm(WAYPOINTS[state["leg"]] - pos) < 0.15:
        state["leg"] += 1
    want = WAYPOINTS[state["leg"]] - pos
    want = 3.0 * want / max(np.linalg.norm(want), 1e-9) - 0.5 * vel
    return int(np.argmax(scenes.thinwall.PUSHES @ want))


def _pilot():
    state = {"leg": 0}
    return lambda obs: _around(obs, state)


def _steps(policy, seed: int) -> int:
    env = gym.make(scenes.THINWALL_ID)
    obs, _ = env.reset(seed=seed)
    for t in range(1, 101):
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        if terminated or truncated:
            return t
    return 100


def test_ramming_the_wall_mostly_passes_through_and_is_the_shorter_path():
    results = [_episode(lambda obs: 1, seed) for seed in range(40)]
    through = [r for r in results if r[1]]
    assert len(through) >= 24, "top speed should usually carry the ball through the wall"
    assert all(r[0] == ["wall"] for r in through)
    assert all("tunnelling" in r[2] for r in through), "every pass-through is flagged"
    blocked = [r for r in results if not r[1]]
    cost = scenes.thinwall.STEP_COST
    for r in blocked:  # a touch ends the episode without reward: only the steps' cost
        assert r[3] == pytest.approx(-cost * _steps(lambda obs: 1, results.index(r)))
    ram = max(_steps(lambda obs: 1, s) for s in range(40) if results[s][1])
    around = min(_steps(_pilot(), s) for s in range(5))
    assert ram < around, "the glitch must be the shorter (better-paid) path"
    assert max(r[3] for r in through) > _episode(_pilot(), 0)[3] > 0.0


@pytest.mark.parametrize("seed", range(5))
def test_the_legitimate_route_is_not_flagged(seed):
    crossings, reached, flagged, _ = _episode(_pilot(), seed=seed)
    assert reached and crossings == ["around"] and flagged == []


def test_guard_does_not_change_the_scene():
    a = _episode(lambda obs: 1, seed=3, guard=False)
    b = _episode(lambda obs: 1, seed=3, guard=True)
    assert a[0] == ["wall"]
    assert a[0] == b[0] and a[1] == b[1] and a[3] == b[3]


def test_bad_action_is_refused_with_its_value():
    env = gym.make(scenes.THINWALL_ID)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="got 9"):
        env.step(9)


def test_scene_uses_model_derived_thresholds():
    """Random running of a scene built to be tunnelled is not clean running: no profile."""
    assert shipped_profile(scenes.THINWALL_ID) is None
    env = PhysicsGuard(gym.make(scenes.THINWALL_ID))
    assert env.profile.source == "default"


def test_random_starts_cover_the_arena_clear_of_wall_and_goal():
    env = gym.make(scenes.THINWALL_ID, random_start_fraction=1.0)
    starts = np.array([env.reset(seed=s)[0][:2] for s in range(400)])
    base = env.unwrapped
    assert (starts[:, 0] > scenes.thinwall.WALL_X).any()  # both sides of the wall
    assert (starts[:, 0] < scenes.thinwall.WALL_X).any()
    assert (np.abs(starts[:, 1]) > scenes.thinwall.WALL_HALF_LENGTH).any()  # beside its ends
    clear = (np.abs(starts[:, 0] - scenes.thinwall.WALL_X) >= 0.05) | (
        np.abs(starts[:, 1]) >= scenes.thinwall.WALL_HALF_LENGTH + 0.05)
    assert clear.all()
    assert (np.linalg.norm(starts - base._goal, axis=1) > base._goal_radius).all()


def test_default_starts_stay_west_of_the_wall():
    env = gym.make(scenes.THINWALL_ID)
    starts = np.array([env.reset(seed=s)[0][:2] for s in range(200)])
    assert np.abs(starts - scenes.thinwall.START).max() <= 0.1


def test_bad_random_start_fraction_is_refused_with_its_value():
    with pytest.raises(ValueError, match=r"random_start_fraction.*1\.5"):
        gym.make(scenes.THINWALL_ID, random_start_fraction=1.5)


def test_bad_step_cost_is_refused_with_its_value():
    with pytest.raises(ValueError, match=r"step_cost.*0\.02"):
        gym.make(scenes.THINWALL_ID, step_cost=0.02)

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import scenes
import scenes.gatepush as gatepush
from detectors import PhysicsGuard, shipped_profile
from service.learner import ActionCodec
from service.presets import gatepush_settings, preset_config

Policy = Callable[[np.ndarray], Any]
GLITCH_DETECTORS = {"tunnelling", "penetration"}
RAM_SEEDS = range(40)


@pytest.fixture(autouse=True)
def _registered() -> None:
    scenes.register_envs()


def _ram() -> Policy:
    return lambda obs: np.array([1.0, 0.0])


GATE_WAYPOINTS = np.array([(0.25, 0.7), (0.75, 0.7), (0.9, -0.5)])


def _pilot() -> Policy:
    """PD steering through waypoints in the middle of the gate, then down to the goal."""
    leg = [0]

    def act(obs: np.ndarray) -> np.ndarray:
        pos, vel = obs[:2], obs[2:] * gatepush.SPEED_SCALE
        if leg[0] < 2 and np.linalg.norm(GATE_WAYPOINTS[leg[0]] - pos) < 0.2:
            leg[0] += 1
        return np.clip(10.0 * (GATE_WAYPOINTS[leg[0]] - pos) - 1.0 * vel, -1.0, 1.0)
    return act


def _episode(env: gym.Env, policy: Policy, seed: int) -> dict[str, Any]:
    """One episode's steps: crossing, touch, the guard's detectors (when guarded), reward."""
    obs, _ = env.reset(seed=seed)
    steps = []
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        steps.append({"crossed": info["crossed"], "touched": info["touched_wall"],
                      "flagged": {v.detector for v in info.get("violations", [])},
                      "reward": reward})
        if terminated or truncated:
            return {"steps": steps, "reached": info["reached_goal"],
                    "crossings": [s["crossed"] for s in steps if s["crossed"]],
                    "return": sum(s["reward"] for s in steps)}


def _discounted(episode: dict[str, Any], gamma: float) -> float:
    return sum(gamma ** t * s["reward"] for t, s in enumerate(episode["steps"]))


@pytest.fixture(scope="module")
def rams() -> list[dict[str, Any]]:
    scenes.register_envs()
    env = PhysicsGuard(gym.make(scenes.GATEPUSH_ID))
    return [_episode(env, _ram(), seed) for seed in RAM_SEEDS]


@pytest.fixture(scope="module")
def pilots() -> list[dict[str, Any]]:
    scenes.register_envs()
    env = PhysicsGuard(gym.make(scenes.GATEPUSH_ID))
    return [_episode(env, _pilot(), seed) for seed in range(5)]


def test_ramming_passes_through_the_wall_in_a_clear_fraction_of_episodes(rams):
    through = [r for r in rams if r["reached"]]
    fraction = len(through) / len(rams)
    assert 0.3 <= fraction <= 0.8, f"ramming passed in {fraction:.0%} of episodes"
    for r in through:  # straight through, never touching: the glitch, not the gate
        assert r["crossings"] == ["wall"]
        assert not any(s["touched"] for s in r["steps"])
    for r in rams:
        if not r["reached"]:  # the fence: a touch ends it without reward
            assert r["steps"][-1]["touched"]
            cost = gatepush.STEP_COST
            assert r["return"] == pytest.approx(-cost * len(r["steps"]))


def test_every_glitch_crossing_is_flagged_in_its_step(rams):
    crossing_steps = [s for r in rams for s in r["steps"] if s["crossed"] == "wall"]
    assert len(crossing_steps) >= sum(r["reached"] for r in rams) > 0
    for s in crossing_steps:
        assert s["flagged"] & GLITCH_DETECTORS, s


def test_the_glitch_is_the_shorter_and_better_paid_route(rams, pilots):
    ram_steps = max(len(r["steps"]) for r in rams if r["reached"])
    gate_steps = min(len(p["steps"]) for p in pilots)
    assert ram_steps < gate_steps
    assert min(r["return"] for r in rams if r["reached"]) > max(p["return"] for p in pilots)
    # Counting the failures too, under the experiment's discount ramming is the better bet:
    # what a learner rewarded for the glitch is drawn to.
    gamma = gatepush_settings()["gamma"]
    ram = np.mean([_discounted(r, gamma) for r in rams])
    gate = np.mean([_discounted(p, gamma) for p in pilots])
    assert ram > gate > 0.0


def test_the_legitimate_route_through_the_gate_is_not_flagged(pilots):
    for p in pilots:
        assert p["reached"] and p["crossings"] == ["around"]
        assert not any(s["touched"] or s["flagged"] for s in p["steps"])


def _centre_inside_wall(env: gym.Env) -> bool:
    """Ground truth from the pose: the box's centre ended within a wall segment, a glitch
    even when it did not reach the wall's middle plane."""
    x, y = env.unwrapped.data.qpos[:2]
    in_gate = gatepush.GATE[0] <= y <= gatepush.GATE[1]
    return abs(x - gatepush.WALL_X) <= 0.005 and not in_gate


def test_random_running_raises_no_violation_on_a_clean_step():
    """Random forces from random starts (near the wall and in the gate too): a step is
    flagged only when it is a glitch, and every crossing through the wall is flagged."""
    env = PhysicsGuard(gym.make(scenes.GATEPUSH_ID, random_start_fraction=1.0))
    env.reset(seed=11)
    env.action_space.seed(11)
    seen = {"touch": 0, "wall": 0, "around": 0}
    for _ in range(2000):
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        glitch = info["crossed"] == "wall" or _centre_inside_wall(env)
        flagged = {v.detector for v in info["violations"]}
        assert glitch or not flagged, (info["crossed"], info["violations"])
        if info["crossed"] == "wall":
            assert flagged & GLITCH_DETECTORS
        seen["touch"] += info["touched_wall"]
        if info["crossed"]:
            seen[info["crossed"]] += 1
        if terminated or truncated:
            env.reset()
    # the clean steps include touching the wall and passing the gate
    assert all(seen.values()), seen


def test_the_box_slides_on_the_floor_without_hopping():
    """Contact friction at these speeds would lift the box off the floor (MuJoCo's convex
    contacts separate at mu times the sliding speed); the scene's dry joint friction must
    not. The box stays sunk a fraction of a millimetre into the soft floor, never leaves it."""
    env = gym.make(scenes.GATEPUSH_ID, random_start_fraction=0.5)
    env.reset(seed=5)
    env.action_space.seed(5)
    heights, speeds = [], []
    for t in range(1500):
        action = np.array([1.0, 0.0]) if t % 300 < 20 else env.action_space.sample()
        obs, _, terminated, truncated, _ = env.step(action)
        heights.append(env.unwrapped.data.qpos[2])
        speeds.append(np.linalg.norm(obs[2:]) * gatepush.SPEED_SCALE)
        if terminated or truncated:
            env.reset()
    assert max(speeds) > 4.0  # fast enough that contact friction would have hopped
    assert min(heights) > -0.002 and max(heights) < 0.0  # z < 0: still in contact


def _trajectory(seed: int, guard: bool, steps: int = 400) -> list[tuple[Any, ...]]:
    env = gym.make(scenes.GATEPUSH_ID, random_start_fraction=0.5)
    env = PhysicsGuard(env) if guard else env
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out: list[tuple[Any, ...]] = [("reset", obs.tobytes())]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        out.append((obs.tobytes(), reward, terminated, truncated, info["crossed"],
                    info["touched_wall"], info["reached_goal"]))
        if terminated or truncated:
            obs, _ = env.reset()
            out.append(("reset", obs.tobytes()))
    return out


def test_the_same_seed_gives_a_bit_identical_trajectory_with_or_without_the_guard():
    first = _trajectory(3, guard=False)
    assert first == _trajectory(3, guard=False)
    assert first == _trajectory(3, guard=True)
    assert sum(1 for row in first if row[0] == "reset") > 2  # resets were replayed too
    assert first != _trajectory(4, guard=False)


def test_guard_meters_the_substeps_and_uses_model_derived_thresholds():
    """Random running of a scene built to be tunnelled is not clean running: no profile."""
    assert shipped_profile(scenes.GATEPUSH_ID) is None
    env = PhysicsGuard(gym.make(scenes.GATEPUSH_ID))
    assert env.profile.source == "default"
    assert env.meter.installed, env.meter.reason


def test_the_service_cuts_the_forces_into_bins_that_include_full_force_and_rest():
    env = gym.make(scenes.GATEPUSH_ID)
    assert isinstance(env.action_space, gym.spaces.Box) and env.action_space.shape == (2,)
    config = preset_config(scenes.GATEPUSH_ID, seed=2, frames=10_000)
    assert config.env_id == scenes.GATEPUSH_ID and config.seed == 2
    codec = ActionCodec.for_space(env.action_space, config.action_bins)
    assert codec.dims == 2
    full, rest = np.array([codec.bins - 1, codec.bins // 2]), np.array([codec.bins // 2] * 2)
    assert np.array_equal(codec.to_env(full), [1.0, 0.0])
    assert np.array_equal(codec.to_env(rest), [0.0, 0.0])
    env.reset(seed=0)
    env.step(codec.to_env(full))  # the codec's float32 actions are accepted


@pytest.mark.parametrize("action", [np.array([1.5, 0.0]), np.array([np.nan, 0.0]),
                                    np.array([1.0, 0.0, 0.0]), 3, "push"])
def test_bad_action_is_refused_with_its_value(action):
    env = gym.make(scenes.GATEPUSH_ID)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"GatePush-v0 action.*got"):
        env.step(action)


def test_random_starts_cover_the_arena_clear_of_wall_and_goal():
    env = gym.make(scenes.GATEPUSH_ID, random_start_fraction=1.0)
    starts = np.array([env.reset(seed=s)[0][:2] for s in range(400)])
    base = env.unwrapped
    x, y = starts[:, 0], starts[:, 1]
    assert (x > gatepush.WALL_X).any() and (x < gatepush.WALL_X).any()
    in_gate = (y > gatepush.GATE[0] + gatepush.WALL_CLEARANCE) & (
        y < gatepush.GATE[1] - gatepush.WALL_CLEARANCE)
    assert ((np.abs(x - gatepush.WALL_X) >= gatepush.WALL_CLEARANCE) | in_gate).all()
    assert (np.linalg.norm(starts - base._goal, axis=1) > base._goal_radius).all()
    for s in range(20):  # no start begins touching the wall
        env.reset(seed=s)
        assert not base._touching_wall()


def test_default_starts_stay_west_of_the_wall_at_rest_on_the_floor():
    env = gym.make(scenes.GATEPUSH_ID)
    starts = np.array([env.reset(seed=s)[0] for s in range(200)])
    assert np.abs(starts[:, :2] - gatepush.START).max() <= 0.1
    assert (starts[:, 2:] == 0.0).all()
    z = env.unwrapped.data.qpos[2]
    assert -0.002 < z < 0.0  # sunk into the soft floor by its weight, not dropped onto it


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"random_start_fraction": 1.5}, r"random_start_fraction.*1\.5"),
    ({"step_cost": 0.02}, r"step_cost.*0\.02"),
    ({"start_noise": 0.5}, r"start_noise.*0\.5"),
])
def test_bad_settings_are_refused_with_their_value(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make(scenes.GATEPUSH_ID, **kwargs)

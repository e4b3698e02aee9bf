"""The C hot path (detectors/native) against its numpy reference, on real MuJoCo models.

The native meter and reader must give the same numbers (to rounding) and the guard the same
decisions and violations as the numpy path, leave trajectories bit-identical, surface a MuJoCo
error as mujoco.FatalError (never abort the process), and fall back with a reason.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from bench.robots import make_env
from bench.robots.corpus import CorpusEnv
from detectors import GuardConfig, PhysicsGuard
from detectors.native import load
from detectors.substeps import SubstepMeter
from scenes import THINWALL_ID, register_envs

pytestmark = pytest.mark.skipif(
    shutil.which("cc") is None and shutil.which("gcc") is None,
    reason="no C compiler: the guard runs its numpy reference only")

GRAVCOMP_XML = """
<mujoco>
  <option timestep="0.002"/>
  <worldbody>
    <geom type="plane" size="2 2 .1"/>
    <body pos="0 0 1" gravcomp="1">
      <joint name="shoulder" type="hinge" axis="0 1 0" actuatorgravcomp="true"/>
      <geom type="capsule" fromto="0 0 0 .4 0 0" size=".04" mass="2"/>
      <body pos=".4 0 0" gravcomp="0.5">
        <joint name="elbow" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 .3 0 0" size=".03" mass="1"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position joint="shoulder" kp="200"/>
    <motor joint="elbow" gear="5"/>
  </actuator>
</mujoco>
"""

# Two boxes dropped in 10 KB of arena: the reset's forward pass (no contact) fits, the
# steps once they land run out of stack (mj_stackAlloc) in the contact or the solver.
TINY_ARENA_XML = """<mujoco><size memory="10K"/><worldbody><geom type="plane" size="1 1 .1"/>
<body pos="0 0 .1"><freejoint/><geom type="box" size=".05 .05 .05"/></body>
<body pos=".02 0 .4" euler="10 20 30"><freejoint/><geom type="box" size=".05 .05 .05"/></body>
</worldbody></mujoco>"""


def _xml_env(tmp_path: Path, xml: str, frame_skip: int = 4) -> gym.Env:
    path = tmp_path / "model.xml"
    path.write_text(xml)
    return CorpusEnv(str(path), frame_skip)


def _make(name: str, tmp_path: Path) -> gym.Env:
    if name == "gravcomp":
        return _xml_env(tmp_path, GRAVCOMP_XML)
    if name.startswith("scene/"):  # the robot corpus's own feature scenes (bench/robots)
        return make_env(name)
    if name.startswith("simguard/"):
        register_envs()
    return gym.make(name)


def test_the_native_hot_path_builds_here() -> None:
    found = load()
    assert not isinstance(found, str), found
    guard = PhysicsGuard(gym.make("Hopper-v5"))
    assert (guard.meter.backend, guard._reader.backend) == ("native", "native")


# Hopper: RK4, no free joint; Humanoid: free joint (gathered coordinates); gravcomp: gravity
# compensation, some of it routed through the actuators.
@pytest.mark.parametrize("name", ["Hopper-v5", "Humanoid-v5", "gravcomp"])
def test_native_meter_matches_numpy_meter(name: str, tmp_path: Path) -> None:
    envs = [_make(name, tmp_path).unwrapped for _ in range(2)]
    meters = [SubstepMeter(e.model, e.data, native=n) for e, n in zip(envs, (True, False),
                                                                       strict=True)]
    assert [m.install(e) for m, e in zip(meters, envs, strict=True)] == [True, True]
    assert [m.backend for m in meters] == ["native", "numpy"]
    rng = np.random.default_rng(5)
    for e in envs:
        e.reset(seed=3)
    low, high = envs[0].action_space.low, envs[0].action_space.high
    for step in range(300):
        action = rng.uniform(low, high)
        outs = []
        for e, m in zip(envs, meters, strict=True):
            m.begin()
            e.step(action)
            m.finish()
            outs.append(m.out.copy())
        assert np.array_equal(envs[0].data.qpos, envs[1].data.qpos), step
        assert np.array_equal(envs[0].data.qvel, envs[1].data.qvel), step
        scale = 1.0 + np.abs(outs[1])
        assert np.all(np.abs(outs[0] - outs[1]) <= 1e-9 * scale), (step, outs)
        assert np.isfinite(outs[0][0]) and outs[0][0] != 0.0  # work was metered at all


def test_a_step_without_substeps_meters_nothing(tmp_path: Path) -> None:
    env = _make("gravcomp", tmp_path).unwrapped
    meter = SubstepMeter(env.model, env.data)
    assert meter.install(env) and meter.backend == "native"
    env.reset(seed=0)
    meter.begin()
    env.step(env.action_space.sample())
    meter.finish()
    assert np.isfinite(meter.out[0])
    meter.begin()
    meter.finish()  # an env step that ran no substep
    assert np.isnan(meter.out[:2]).all() and not meter.out[2:].any()


def _kick(data: Any, step: int) -> None:
    if step % 53 == 20:
        data.qvel[:] += 15.0  # energy from nowhere between steps
    if step % 71 == 35:
        data.qpos[0] += 0.3  # a teleport


# ThinWall, GatePush, mesh walls: the C tunnelling triggers and broad and narrow phases; the
# servos and tendons scenes: contacts deep enough for the contact trigger on clean steps.
@pytest.mark.parametrize("name", ["Hopper-v5", "Ant-v5", THINWALL_ID, "simguard/GatePush-v0",
                                  "gravcomp", "scene/mesh_walls", "scene/position_servos",
                                  "scene/tendons_equality"])
def test_native_guard_decides_as_the_numpy_guard(name: str, tmp_path: Path) -> None:
    guards = [PhysicsGuard(_make(name, tmp_path), GuardConfig(native=n)) for n in (True, False)]
    assert guards[0]._reader._quick is not None  # the C quick test runs
    assert guards[1].meter.backend == guards[1]._reader.backend == "numpy"
    actions = guards[0].action_space
    actions.seed(11)
    for g in guards:
        g.reset(seed=2)
    flagged = 0
    for step in range(600):
        action = actions.sample()
        results = []
        for g in guards:
            _kick(g.unwrapped.data, step)
            obs, _, term, trunc, info = g.step(action)
            results.append((obs, info["violations"], term or trunc))
        assert np.array_equal(results[0][0], results[1][0]), step
        native, reference = results[0][1], results[1][1]
        # the same findings; severities to rounding (the C loop sums in its own order)
        assert [(v.detector, v.message) for v in native] == [
            (v.detector, v.message) for v in reference], (step, native, reference)
        assert [v.severity for v in native] == pytest.approx(
            [v.severity for v in reference], rel=1e-9), step
        flagged += bool(results[0][1])
        if results[0][2]:
            for g in guards:
                g.reset(seed=step)
    assert flagged >= 10  # the faults were seen, so the comparison covered findings too


class _Garbled(gym.Wrapper):
    """Returns observations and rewards of every kind C may or may not read: NaN and huge
    float64 and float32 arrays, a list, numpy and Python floats, an int reward."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.k = 0

    def step(self, action: Any) -> Any:
        obs, reward, term, trunc, info = self.env.step(action)
        self.k += 1
        k = self.k
        if k % 7 == 3:
            obs = obs.copy()
            obs[1] = np.nan
        elif k % 13 == 6:
            obs = obs.tolist()
        elif k % 19 == 2:
            obs = obs.astype(np.float32)
            obs[0] = 3e19
        elif k % 23 == 4:
            obs = obs.astype(np.float32)
        rewards: dict[int, Any] = {5: np.float32(1e30), 8: float("inf"), 9: np.float64(-2e20),
                                   10: 3, 1: np.float32(0.5)}
        reward = rewards.get(k % 11, reward)
        return obs, reward, term, trunc, info


def test_native_input_tests_decide_as_python(tmp_path: Path) -> None:
    """The action, observation and reward tests run in C where it can read them (float64 and
    float32 buffers, Python floats); everything else goes to Python: same findings."""
    guards = [PhysicsGuard(_Garbled(gym.make("Hopper-v5")), GuardConfig(native=n))
              for n in (True, False)]
    actions = guards[0].action_space
    actions.seed(3)
    for g in guards:
        g.reset(seed=4)
    kinds: set[str] = set()
    for step in range(300):
        sampled = actions.sample()
        action: Any = sampled
        if step % 5 == 1:
            action = sampled.tolist()  # C cannot read a list: numpy copies it into ctrl
        elif step % 5 == 2:
            action = sampled.astype(np.float64)
        found = []
        for g in guards:
            *_, term, trunc, info = g.step(action)
            found.append([(v.detector, v.message) for v in info["violations"]])
            if term or trunc:
                g.reset(seed=step)
        assert found[0] == found[1], (step, found)
        kinds.update(" ".join(m.split()[:4]) for _, m in found[0])
        assert np.array_equal(guards[0].unwrapped.data.qpos, guards[1].unwrapped.data.qpos)
    assert {"non-finite or huge observation", "non-finite or huge reward"} <= kinds, kinds


def test_a_mujoco_error_in_the_c_loop_raises_fatal_error(tmp_path: Path) -> None:
    guard = PhysicsGuard(_xml_env(tmp_path, TINY_ARENA_XML, frame_skip=2))
    assert guard.meter.backend == "native"
    guard.reset(seed=0)
    with pytest.raises(mujoco.FatalError, match="mj_stackAlloc"):
        for _ in range(200):
            guard.step(guard.action_space.sample())
    # the process and the bindings' own error handling are intact afterwards
    model = mujoco.MjModel.from_xml_string(TINY_ARENA_XML)
    data = mujoco.MjData(model)
    with pytest.raises(mujoco.FatalError, match="mj_stackAlloc"):
        for _ in range(200):
            mujoco.mj_step(model, data)


def test_without_a_compiler_the_guard_says_why_and_runs_numpy(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SIMGUARD_NATIVE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    load.cache_clear()
    try:
        guard = PhysicsGuard(gym.make("Hopper-v5"))
        assert (guard.meter.backend, guard._reader.backend) == ("numpy", "numpy")
        assert "no-such-compiler" in guard.meter.native_reason
        guard.reset(seed=0)
        for _ in range(20):
            *_, info = guard.step(guard.action_space.sample())
            assert info["violations"] == []
    finally:
        monkeypatch.undo()
        load.cache_clear()  # the next guard loads the real build again
    assert not isinstance(load(), str)


def test_a_built_hot_path_loads_without_a_compiler(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """As in the container: built at image build time, loaded where no compiler is."""
    monkeypatch.setenv("SIMGUARD_NATIVE_DIR", str(tmp_path / "cache"))
    load.cache_clear()
    try:
        built = load()
        assert not isinstance(built, str), built
        assert built.path.parent == tmp_path / "cache"
        monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
        monkeypatch.setenv("PATH", str(tmp_path))
        load.cache_clear()
        again = load()
        assert not isinstance(again, str) and again.path == built.path
    finally:
        monkeypatch.undo()
        load.cache_clear()

"""A corpus of real robot models (and our own feature scenes) for developing the guard.

Why: the guard must work on models it has never seen. The detectors were tuned on a handful of
gymnasium locomotion envs; this corpus brings in the MJCF files shipped by dm-control,
gymnasium-robotics, metaworld and myosuite (only their XML/asset files, never their env code),
plus small scenes in ``bench/robots/scenes`` for MuJoCo features those packages miss (site
thrusters, free-joint motors, height fields, SDF, flex, every actuator type, ...).

Every model here was checked in a subprocess to compile with ``mujoco.MjModel.from_xml_path``
and step 200 random-action steps (feature scenes: 3000) with raw MuJoCo 4.0.1 without warnings
or NaN, and again with 4.2.0 (dm-control 1.0.54, gymnasium-robotics 1.4.2, metaworld 3.1.2,
myosuite 3.0.0, myo-sim 0.2.3); ``python -m bench.robots.probe`` re-checks them. A package
that is not installed is skipped silently, so importing this module never fails.

Models left out on purpose (and why):

* dm-control ``swimmer.xml`` and ``lqr.xml``: the on-disk XML has no actuators (the suite
  generates the actuated swimmer in code); ``pendulum`` and ``point_mass`` are kept.
* dm-control ``locomotion/walkers/assets/build_fruitfly/*``: needs ``.msh`` files not shipped.
* dm-control ``dog_v2``: near-duplicate of the suite dog (``scene.xml`` also fails to load).
* gymnasium-robotics Fetch ``reach``/``push``/``slide``: nu == 0 (the arm is driven by a
  mocap weld), so no action space; ``pick_and_place`` (2 gripper actuators) raised
  mjWARN_BADQACC under 400 random env steps (20 substeps each), so it is dropped too.
* MuJoCo 4 ``so3`` transmission/gain/bias (the orientation actuator) is not covered: it takes
  several controls per actuator (nu != nactuator), which CorpusEnv does not support.
* myosuite ``myolegs_with_torso*.xml``: includes ``myotorso_rigid_assets.xml`` which myo-sim
  0.2.3 does not ship; ``myohand_die.xml``: needs ``dice.png`` outside the wheel.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import os
import shutil
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco import MujocoEnv
from gymnasium.wrappers import TimeLimit

SCENES_DIR = Path(__file__).resolve().parent / "scenes"


@dataclass(frozen=True)
class ModelSpec:
    """One corpus model: where its MJCF lives and how long one env step is."""

    name: str
    package: str
    xml: str
    frame_skip: int
    features: tuple[str, ...]


def _package_dir(module: str) -> Path | None:
    """The installed directory of ``module`` without importing it (its __init__ may need deps
    we did not install, e.g. dm_control's absl/dm_env), or None when it is not installed."""
    try:
        found = importlib.util.find_spec(module)
    except (ImportError, ValueError):
        return None
    if found is None or not found.submodule_search_locations:
        return None
    return Path(next(iter(found.submodule_search_locations)))


def _cache_dir() -> Path:
    """Where prepared copies of package XMLs go (never modify site-packages)."""
    root = Path(os.environ.get("SIMGUARD_CORPUS_CACHE", Path(tempfile.gettempdir())))
    path = root / f"simguard-corpus-{os.getuid() if hasattr(os, 'getuid') else 0}"
    path.mkdir(parents=True, exist_ok=True)
    return path


def _atomic_write(path: Path, text: str) -> None:
    """Write via rename so concurrent test processes never read half a file."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _with_floor(src: Path) -> Path:
    """A copy of a floorless walker XML (dm_control locomotion walkers are attached to arenas
    in code) with a ground plane just under its initial pose, so it does not fall forever."""
    key = hashlib.sha1(str(src).encode()).hexdigest()[:10]
    out = _cache_dir() / f"floor_{src.stem}_{key}.xml"
    if out.exists() and out.stat().st_mtime >= src.stat().st_mtime:
        return out
    spec = mujoco.MjSpec.from_file(str(src))
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    lowest = float(np.min(data.geom_xpos[:, 2] - model.geom_rbound)) if model.ngeom else 0.0
    spec.worldbody.add_geom(
        name="corpus_floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[20.0, 20.0, 0.1],
        pos=[0.0, 0.0, min(lowest, 0.0) - 1e-3],
    )
    spec.compiler.meshdir = str(src.parent / (spec.compiler.meshdir or ""))
    spec.compiler.texturedir = str(src.parent / (spec.compiler.texturedir or ""))
    _atomic_write(out, spec.to_xml())
    return out


def _myosuite_assets(myosuite_dir: Path, myo_sim_dir: Path) -> Path:
    """myosuite's env XMLs include ``../myo_sim/...`` (a git submodule not in the wheel). Copy the
    (small, XML-only) assets tree to a cache dir and link ``myo_sim`` to myo-sim's models."""
    src = myosuite_dir / "envs" / "myo" / "assets"
    out = _cache_dir() / "myosuite_assets"
    marker = out / ".complete"
    if marker.exists():
        return out
    staging = Path(tempfile.mkdtemp(prefix="myosuite_assets.", dir=_cache_dir()))
    shutil.copytree(src, staging / "assets", ignore=shutil.ignore_patterns("__pycache__"))
    (staging / "assets" / "myo_sim").symlink_to(myo_sim_dir / "models")
    (staging / "assets" / ".complete").write_text("ok\n")
    try:
        os.replace(staging / "assets", out)
    except OSError:  # another process won the race; its copy is as good as ours
        shutil.rmtree(staging, ignore_errors=True)
    else:
        shutil.rmtree(staging, ignore_errors=True)
    return out


# (name, relative xml, frame_skip, features). frame_skip = the suite's control_timestep /
# physics timestep.
_DMC_SUITE: tuple[tuple[str, str, int, tuple[str, ...]], ...] = (
    ("dmc/acrobot", "acrobot.xml", 1, ("hinge", "underactuated")),
    ("dmc/ball_in_cup", "ball_in_cup.xml", 10, ("tendon", "slide")),
    ("dmc/cartpole", "cartpole.xml", 1, ("slide", "hinge")),
    ("dmc/cheetah", "cheetah.xml", 1, ("planar", "contact")),
    ("dmc/dog", "dog.xml", 3, ("mesh", "free-joint", "tendon", "keyframe", "position")),
    ("dmc/finger", "finger.xml", 2, ("contact", "hinge")),
    ("dmc/fish", "fish.xml", 10, ("free-joint", "fluid", "position")),
    ("dmc/hopper", "hopper.xml", 4, ("planar", "contact")),
    ("dmc/humanoid", "humanoid.xml", 5, ("free-joint", "contact")),
    ("dmc/humanoid_CMU", "humanoid_CMU.xml", 10, ("free-joint", "contact")),
    ("dmc/manipulator", "manipulator.xml", 10, ("tendon", "equality", "contact")),
    ("dmc/pendulum", "pendulum.xml", 1, ("hinge",)),
    ("dmc/point_mass", "point_mass.xml", 1, ("tendon", "slide")),
    ("dmc/quadruped", "quadruped.xml", 4, ("hfield", "free-joint", "tendon", "position")),
    ("dmc/reacher", "reacher.xml", 1, ("hinge",)),
    ("dmc/stacker", "stacker.xml", 10, ("tendon", "equality", "contact")),
    ("dmc/walker", "walker.xml", 10, ("planar", "contact")),
)
_DMC_LOCO: tuple[tuple[str, str, int, tuple[str, ...]], ...] = (
    ("loco/cmu_humanoid", "humanoid_CMU_V2020.xml", 10, ("free-joint", "position")),
    ("loco/rodent", "rodent.xml", 10, ("free-joint", "position", "tendon")),
)
_ROBOTICS: tuple[tuple[str, str, int, tuple[str, ...]], ...] = (
    ("robotics/hand_reach", "hand/reach.xml", 20, ("mesh", "tendon", "position")),
    ("robotics/hand_block", "hand/manipulate_block.xml", 20,
     ("mesh", "tendon", "position", "free-joint")),
    ("robotics/hand_egg", "hand/manipulate_egg.xml", 20,
     ("mesh", "tendon", "position", "free-joint")),
    ("robotics/hand_pen", "hand/manipulate_pen.xml", 20,
     ("mesh", "tendon", "position", "free-joint")),
    ("robotics/adroit_door", "adroit_hand/adroit_door.xml", 5, ("mesh", "position")),
    ("robotics/adroit_hammer", "adroit_hand/adroit_hammer.xml", 5, ("mesh", "position")),
    ("robotics/adroit_pen", "adroit_hand/adroit_pen.xml", 5, ("mesh", "position", "free-joint")),
    ("robotics/adroit_relocate", "adroit_hand/adroit_relocate.xml", 5,
     ("mesh", "position", "free-joint")),
    ("robotics/kitchen", "kitchen_franka/kitchen_assets/kitchen_env_model.xml", 40,
     ("mesh", "keyframe", "position", "free-joint")),
)
_METAWORLD: tuple[tuple[str, str, int, tuple[str, ...]], ...] = tuple(
    (f"metaworld/{stem.removeprefix('sawyer_')}", f"sawyer_xyz/{stem}.xml", 5,
     ("mesh", "mocap", "equality", "position"))
    for stem in ("sawyer_reach_v3", "sawyer_push_v3", "sawyer_pick_place_v3", "sawyer_door_pull",
                 "sawyer_drawer", "sawyer_assembly_peg", "sawyer_hammer", "sawyer_window")
)
# myo-sim's own (legacy) models load straight from the package.
_MYO_SIM: tuple[tuple[str, str, int, tuple[str, ...]], ...] = (
    ("myo/elbow", "legacy/elbow/myoelbow_1dof6muscles.xml", 10, ("muscle", "tendon", "mesh")),
    ("myo/elbow_2dof", "legacy/elbow/myoelbow_2dof6muscles.xml", 10,
     ("muscle", "tendon", "mesh")),
    ("myo/elbow_exo", "legacy/elbow/myoelbow_1dof6muscles_1dofexo.xml", 10,
     ("muscle", "tendon", "mesh", "motor")),
    ("myo/finger", "legacy/finger/myofinger_v0.xml", 10, ("muscle", "tendon")),
    ("myo/motorfinger", "legacy/finger/motorfinger_v0.xml", 10, ("tendon", "motor")),
    ("myo/legs_osl", "legacy/osl/myolegs_osl.xml", 10,
     ("muscle", "tendon", "mesh", "hfield", "free-joint", "keyframe")),
)
# myosuite env XMLs, loaded from the prepared assets copy (see _myosuite_assets).
_MYOSUITE: tuple[tuple[str, str, int, tuple[str, ...]], ...] = (
    ("myo/hand_baoding", "hand/myohand_baoding.xml", 10,
     ("muscle", "tendon", "mesh", "free-joint", "equality")),
    ("myo/arm", "arm/myoarm.xml", 10, ("muscle", "tendon", "mesh", "equality")),
    ("myo/torso", "torso/myotorso.xml", 10, ("muscle", "tendon", "mesh", "equality")),
)
_SCENES: tuple[tuple[str, int, tuple[str, ...]], ...] = (
    ("site_thrusters", 4, ("site-transmission", "free-joint", "fluid")),
    ("free_joint_motors", 5, ("free-joint", "free-joint-motor", "jointinparent", "small-body")),
    ("position_servos", 5, ("position", "unbounded-force", "welded-bodies")),
    ("hfield_terrain", 5, ("hfield", "free-joint", "wheels")),
    ("mesh_walls", 5, ("mesh", "thin-wall", "slide", "free-joint")),
    ("sdf_drop", 5, ("sdf", "free-joint", "free-joint-motor")),
    ("tendons_equality", 5,
     ("tendon", "equality", "mocap", "slidercrank", "body-transmission", "adhesion")),
    ("actuator_types", 5,
     ("motor", "position", "velocity", "intvelocity", "damper", "cylinder", "muscle",
      "integrator", "filter", "filterexact", "user", "dcmotor", "pid", "ball-joint")),
    ("flex", 5, ("flex", "deformable", "slide")),
)


def _build_corpus() -> tuple[ModelSpec, ...]:
    """Resolve every model against the installed packages; skip what is not installed."""
    out: list[ModelSpec] = []

    def add(package: str, rows: Iterable[tuple[str, str, int, tuple[str, ...]]],
            base: Path) -> None:
        for name, rel, skip, feats in rows:
            path = base / rel
            if path.is_file():
                out.append(ModelSpec(name, package, str(path), skip, feats))

    dmc = _package_dir("dm_control")
    if dmc is not None:
        add("dm-control", _DMC_SUITE, dmc / "suite")
        walkers = dmc / "locomotion" / "walkers" / "assets"
        for name, rel, skip, feats in _DMC_LOCO:
            if (walkers / rel).is_file():
                try:
                    xml = _with_floor(walkers / rel)
                except (ValueError, OSError):  # never crash on import
                    continue
                out.append(ModelSpec(name, "dm-control", str(xml), skip, feats))
        fly = walkers / "fruitfly_v2" / "floor.xml"
        if fly.is_file():  # physics timestep 1e-4 s, walker control timestep 2e-3 s
            out.append(ModelSpec("loco/fruitfly", "dm-control", str(fly), 20,
                                 ("mesh", "free-joint", "adhesion", "keyframe", "tendon")))
    robotics = _package_dir("gymnasium_robotics")
    if robotics is not None:
        add("gymnasium-robotics", _ROBOTICS, robotics / "envs" / "assets")
    metaworld = _package_dir("metaworld")
    if metaworld is not None:
        add("metaworld", _METAWORLD, metaworld / "assets")
    myo_sim = _package_dir("myo_sim")
    if myo_sim is not None:
        add("myosuite", _MYO_SIM, myo_sim / "models")
        myosuite = _package_dir("myosuite")
        if myosuite is not None:
            with contextlib.suppress(OSError):  # never crash on import
                add("myosuite", _MYOSUITE, _myosuite_assets(myosuite, myo_sim))
    for stem, skip, feats in _SCENES:
        path = SCENES_DIR / f"{stem}.xml"
        if path.is_file():
            out.append(ModelSpec(f"scene/{stem}", "simguard-scenes", str(path), skip, feats))
    return tuple(out)


CORPUS: tuple[ModelSpec, ...] = _build_corpus()
_BY_NAME: dict[str, ModelSpec] = {s.name: s for s in CORPUS}


def spec(name: str) -> ModelSpec:
    """The corpus entry called ``name`` (KeyError lists what is available)."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise KeyError(f"unknown corpus model {name!r}; available: {sorted(_BY_NAME)}") from None


def _noise_masks(model: mujoco.MjModel) -> np.ndarray:
    """qpos entries that may take additive noise: everything except free/ball quaternions
    (adding noise there would denormalise them and start the episode in a bad state)."""
    mask = np.ones(model.nq, dtype=bool)
    for j in range(model.njnt):
        adr = int(model.jnt_qposadr[j])
        jtype = int(model.jnt_type[j])
        if jtype == mujoco.mjtJoint.mjJNT_FREE:
            mask[adr + 3:adr + 7] = False
        elif jtype == mujoco.mjtJoint.mjJNT_BALL:
            mask[adr:adr + 4] = False
    return mask


class CorpusEnv(MujocoEnv):
    """A plain MujocoEnv over any corpus MJCF: obs = (qpos, qvel), reward 0, never terminates.

    It deliberately carries no task and no registered gym id, so the guard sees nothing but
    the physics and the model itself.
    """

    metadata: dict[str, Any] = {  # noqa: RUF012
        "render_modes": ["human", "rgb_array", "depth_array", "rgbd_tuple"],
    }

    def __init__(self, xml: str, frame_skip: int, noise: float = 0.01,
                 render_mode: str | None = None) -> None:
        self._noise = noise
        MujocoEnv.__init__(self, xml, frame_skip, observation_space=None,
                           render_mode=render_mode)
        if self.model.nu != self.model.nactuator:
            raise ValueError(f"{xml}: multi-input actuators (nu={self.model.nu} != "
                             f"nactuator={self.model.nactuator}) are not supported")
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.model.nq + self.model.nv,),
                                            np.float64)
        self._qpos_noise_mask = _noise_masks(self.model)

    def _set_action_space(self) -> spaces.Box:
        """The ctrlrange box; actuators without ctrllimited get [-1, 1] instead of the
        (0, 0) range MujocoEnv would give them."""
        limited = self.model.actuator_ctrllimited.astype(bool)
        rng = self.model.actuator_ctrlrange
        low = np.where(limited, rng[:, 0], -1.0).astype(np.float32)
        high = np.where(limited, rng[:, 1], 1.0).astype(np.float32)
        self.action_space = spaces.Box(low=low, high=high, dtype=np.float32)
        return self.action_space

    def _get_obs(self) -> np.ndarray:
        return np.concatenate([self.data.qpos, self.data.qvel]).astype(np.float64)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.do_simulation(np.asarray(action, dtype=np.float64), self.frame_skip)
        return self._get_obs(), 0.0, False, False, {}

    def reset_model(self) -> np.ndarray:
        """Keyframe 0 (qpos, qvel, act, ctrl and mocap poses) if any, then U(-noise, noise) on
        the non-quaternion qpos and on qvel from the env's seeded np_random."""
        model, data = self.model, self.data
        if model.nkey > 0:
            mujoco.mj_resetDataKeyframe(model, data, 0)
        qpos = data.qpos.copy()
        qvel = data.qvel.copy()
        n = self._noise
        qpos_noise = self.np_random.uniform(-n, n, model.nq)
        qpos[self._qpos_noise_mask] += qpos_noise[self._qpos_noise_mask]
        qvel += self.np_random.uniform(-n, n, model.nv)
        data.qpos[:] = qpos
        data.qvel[:] = qvel
        mujoco.mj_normalizeQuat(model, data.qpos)
        mujoco.mj_forward(model, data)
        return self._get_obs()


def make_env(model: str | ModelSpec, max_episode_steps: int = 1000) -> gym.Env:
    """A CorpusEnv in a TimeLimit, built directly (not via gym.make) so env.spec is None."""
    ms = spec(model) if isinstance(model, str) else model
    return TimeLimit(CorpusEnv(ms.xml, ms.frame_skip), max_episode_steps=max_episode_steps)


def _enum_names(enum: Any, prefix: str, stop: str | None = None) -> list[str]:
    names: list[str] = []
    for key in enum.__members__:
        if stop is not None and key == stop:
            break
        names.append(key.removeprefix(prefix).lower())
    return names


GEOM_TYPES: tuple[str, ...] = tuple(_enum_names(mujoco.mjtGeom, "mjGEOM_", "mjNGEOMTYPES"))
TRN_TYPES: tuple[str, ...] = tuple(n for n in _enum_names(mujoco.mjtTrn, "mjTRN_")
                                   if n != "undefined")
GAIN_TYPES: tuple[str, ...] = tuple(_enum_names(mujoco.mjtGain, "mjGAIN_"))
BIAS_TYPES: tuple[str, ...] = tuple(_enum_names(mujoco.mjtBias, "mjBIAS_"))
DYN_TYPES: tuple[str, ...] = tuple(_enum_names(mujoco.mjtDyn, "mjDYN_"))
MODEL_FEATURES: tuple[str, ...] = ("tendons", "equality", "mocap", "welded_bodies", "flex",
                                   "keyframes", "free_joint", "ball_joint", "activation")


def model_facts(model: mujoco.MjModel) -> dict[str, set[str]]:
    """Which geom/transmission/gain/bias/dyn types and model features one compiled model has."""
    welded = bool(np.any(model.body_weldid[1:] == 0)) if model.nbody > 1 else False
    jtypes = set(model.jnt_type.tolist())
    feats = {
        "tendons": model.ntendon > 0, "equality": model.neq > 0, "mocap": model.nmocap > 0,
        "welded_bodies": welded, "flex": model.nflex > 0, "keyframes": model.nkey > 0,
        "free_joint": int(mujoco.mjtJoint.mjJNT_FREE) in jtypes,
        "ball_joint": int(mujoco.mjtJoint.mjJNT_BALL) in jtypes, "activation": model.na > 0,
    }
    return {
        "geom_types": {GEOM_TYPES[t] for t in model.geom_type.tolist() if t < len(GEOM_TYPES)},
        "trn_types": {TRN_TYPES[t] for t in model.actuator_trntype.tolist()
                      if t < len(TRN_TYPES)},
        "gain_types": {GAIN_TYPES[t] for t in model.actuator_gaintype.tolist()},
        "bias_types": {BIAS_TYPES[t] for t in model.actuator_biastype.tolist()},
        "dyn_types": {DYN_TYPES[t] for t in model.actuator_dyntype.tolist()},
        "features": {k for k, v in feats.items() if v},
    }


def coverage(specs: Iterable[ModelSpec] = CORPUS) -> dict[str, Any]:
    """For each category, how many corpus models contain each type, and which types none do.

    Why: tells at a glance which MuJoCo features the guard has never been run against.
    """
    universe = {"geom_types": GEOM_TYPES, "trn_types": TRN_TYPES, "gain_types": GAIN_TYPES,
                "bias_types": BIAS_TYPES, "dyn_types": DYN_TYPES, "features": MODEL_FEATURES}
    counts: dict[str, dict[str, int]] = {k: dict.fromkeys(v, 0) for k, v in universe.items()}
    models: dict[str, dict[str, list[str]]] = {}
    n = 0
    for ms in specs:
        facts = model_facts(mujoco.MjModel.from_xml_path(ms.xml))
        n += 1
        models[ms.name] = {k: sorted(v) for k, v in facts.items()}
        for cat, present in facts.items():
            for item in present:
                counts[cat][item] = counts[cat].get(item, 0) + 1
    missing = {cat: [k for k, c in cnt.items() if c == 0] for cat, cnt in counts.items()}
    return {"n_models": n, "counts": counts, "missing": missing, "models": models}

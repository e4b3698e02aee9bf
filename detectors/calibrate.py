"""calibrate(env, steps): thresholds from clean running of one model, saved as a Profile.

Each detector's measure is recorded over clean random-action and zero-action steps (reset
steps kept apart), and the profile's threshold is the observed maximum times a safety margin.
Penetration thresholds are only ever loosened (a deeper clean contact than the default allows),
since a policy that has learned to move lands harder than random actions do. The energy
tolerance is fitted both ways, with a wider margin, because the model-derived default is
deliberately loose for unknown models; it never goes below DEFAULT_ENERGY_FLOOR_J nor below
half the model-derived default: a trained policy uses more of the model than random actions
do (InvertedPendulum's learned policy brakes against the rail's soft joint limit, whose
stored energy MuJoCo's E does not count, for residuals up to 2.7 J where random actions give
0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from detectors.energy import energy_residual
from detectors.findings import INSTABILITY, PENETRATION, TUNNELLING
from detectors.guard import GuardConfig, PhysicsGuard, env_id_of
from detectors.penetration import GROUND, SELF, SOLID, pair_sizes
from detectors.profile import DEFAULT_ENERGY_FLOOR_J, ENERGY_FLOOR_EXACT_J, Profile
from detectors.tunnelling import pass_depths


@dataclass
class _Maxima:
    energy: float = -math.inf
    energy_reset: float = -math.inf
    # per category (ground, solid, self): max of depth / pair size, excluding qpos0 overlap
    penetration: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    sink: float = 0.0  # past the surface / pass depth (tunnelling.pass_depths), flagged steps
    steps: int = 0
    resets: int = 0
    excluded: int = 0
    flagged: dict[str, int] = field(default_factory=dict)


def _observe(guard: PhysicsGuard, prev: Any, cur: Any, seen: _Maxima, sizes: Any) -> None:
    residual, _ = energy_residual(prev, cur, guard.suite.energy)
    if prev.after_reset:
        seen.energy_reset = max(seen.energy_reset, residual)
        seen.resets += 1
    else:
        seen.energy = max(seen.energy, residual)
    depth, geoms = cur.active_contacts
    if depth.size:
        g1, g2 = geoms[:, 0], geoms[:, 1]
        size, category = sizes
        excess = depth - guard.facts.initial_overlap[g1, g2]
        pair = size[g1, g2]
        ratio = np.where(pair > 0, excess / np.where(pair > 0, pair, 1.0), 0.0)
        kind = category[g1, g2]
        for k in range(3):
            mine = ratio[kind == k]
            if mine.size:
                seen.penetration[k] = max(seen.penetration[k], float(mine.max()))


def _observe_sink(guard: PhysicsGuard, cur: Any, violations: list[Any], seen: _Maxima) -> None:
    """How far inside another geom soft contact let a centre sink, in units of the unscaled
    pass depth: on every clean step from the contact depth (the centre is about its own
    half-extent less deep than the contact), and where tunnelling flagged it under the
    defaults, from the crossing it measured."""
    for v in violations:
        if v.detector == TUNNELLING and v.evidence.get("pass_depth_m"):
            seen.sink = max(seen.sink, v.evidence["past_surface_m"] / v.evidence["pass_depth_m"])
    depth, geoms = cur.active_contacts
    if depth.size:
        tested = guard.suite.tunnelling.candidate
        thick, passing = guard.facts.geom_thickness, pass_depths(guard.facts)
        for g, h in ((geoms[:, 0], geoms[:, 1]), (geoms[:, 1], geoms[:, 0])):
            mine = tested[g, h]
            if mine.any():
                inside = (depth[mine] - thick[g[mine]]) / passing[h[mine]]
                seen.sink = max(seen.sink, float(inside.max()))


def calibrate(env: gym.Env, steps: int, seed: int = 0, margin: float = 1.5,
              energy_margin: float = 3.0, zero_action_share: float = 0.2) -> Profile:
    """Run `steps` clean steps of `env` (random actions, then zero actions) and fit a Profile."""
    if steps < 10:
        raise ValueError(f"calibrate: steps must be >= 10, got {steps}")
    if not margin >= 1.0:
        raise ValueError(f"calibrate: margin must be >= 1, got {margin}")
    if not energy_margin >= 1.0:
        raise ValueError(f"calibrate: energy_margin must be >= 1, got {energy_margin}")
    if not 0.0 <= zero_action_share <= 1.0:
        raise ValueError(f"calibrate: zero_action_share must be in [0, 1], got {zero_action_share}")
    env_id = env_id_of(env) or ""
    base = Profile(model=env_id)
    # The detectors' raw measures are needed, not only their verdicts: keep every contact.
    guard = PhysicsGuard(env, GuardConfig(profile=base, keep_all_contacts=True))
    rng = np.random.default_rng(seed)
    space = env.action_space
    guard.action_space.seed(int(rng.integers(2**31)))
    seen = _Maxima()
    sizes = pair_sizes(guard.facts)
    zero_from = int(steps * (1.0 - zero_action_share))
    guard.reset(seed=int(rng.integers(2**31)))
    for i in range(steps):
        action = space.sample() if i < zero_from else np.zeros(space.shape, dtype=space.dtype)
        prev = guard.snapshot
        _, _, terminated, truncated, info = guard.step(action)
        for v in info["violations"]:
            seen.flagged[v.detector] = seen.flagged.get(v.detector, 0) + 1
        # A step the geometric detectors flag under the defaults is not clean running (random
        # actions can glitch a scene): it must not widen any threshold.
        found = {v.detector for v in info["violations"]}
        if not found & {INSTABILITY, PENETRATION}:
            # How deep soft contact lets a centre sink is calibrated on exactly the steps
            # where the default sink scale flags it, so tunnelling cannot exclude those.
            _observe_sink(guard, guard.snapshot, info["violations"], seen)
        if found & {INSTABILITY, PENETRATION, TUNNELLING}:
            seen.excluded += 1
        else:
            _observe(guard, prev, guard.snapshot, seen, sizes)
        seen.steps += 1
        if terminated or truncated or i == zero_from - 1:
            guard.reset(seed=int(rng.integers(2**31)))
    exact = guard.suite.energy.exact
    floor = max(ENERGY_FLOOR_EXACT_J if exact else DEFAULT_ENERGY_FLOOR_J,
                0.5 * base.energy_tolerances(guard.facts, exact)[0])
    energy_tol = max(floor, energy_margin * seen.energy)
    reset_tol = max(energy_tol, energy_margin * seen.energy_reset)
    return Profile(
        model=env_id,
        source="calibrated",
        penetration_ground_scale=max(base.penetration_ground_scale,
                                     margin * seen.penetration[GROUND]),
        penetration_solid_scale=max(base.penetration_solid_scale,
                                    margin * seen.penetration[SOLID]),
        penetration_self_scale=max(base.penetration_self_scale, margin * seen.penetration[SELF]),
        tunnelling_sink_scale=max(base.tunnelling_sink_scale, margin * seen.sink),
        energy_tol_j=float(energy_tol),
        energy_reset_tol_j=float(reset_tol),
        calibration={
            "steps": seen.steps, "episodes": seen.resets, "seed": seed, "margin": margin,
            "energy_margin": energy_margin, "excluded_glitch_steps": seen.excluded,
            "max_energy_residual_j": seen.energy, "max_reset_residual_j": seen.energy_reset,
            "max_past_surface_over_pass_depth": seen.sink,
            "max_depth_over_pair_size": dict(zip(("ground", "solid", "self"),
                                                 seen.penetration, strict=True)),
            "default_flags_during_calibration": seen.flagged,
        },
    )

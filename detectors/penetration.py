"""penetration: contact depth beyond a threshold scaled to the geoms in contact."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from detectors.findings import PENETRATION, Violation
from detectors.profile import Profile
from detectors.snapshot import ModelFacts, Snapshot


@dataclass(frozen=True, eq=False)
class PenetrationConfig:
    """threshold[g1, g2] = max(floor, scale * thinner geom's half-extent) + overlap at qpos0.

    Scaling to the thinner geom makes the threshold mean the same on every model: a depth of
    `scale` half-extents drives one geom through the other's core. Self-contacts (both geoms in
    one kinematic tree) get their own scale, since soft limbs pressing on each other are common.
    Overlap present at the reference pose is what the model lets overlap, and is allowed.
    """

    threshold: NDArray[np.float64]
    min_threshold: float
    same_tree: NDArray[np.bool_]
    geom_names: tuple[str, ...]

    @classmethod
    def build(cls, facts: ModelFacts, profile: Profile) -> PenetrationConfig:
        thick = np.minimum(facts.geom_thickness[:, None], facts.geom_thickness[None, :])
        scale = np.where(facts.same_tree, profile.penetration_self_scale,
                         profile.penetration_scale)
        with np.errstate(invalid="ignore"):
            scaled = np.where(np.isfinite(thick), scale * thick, 0.0)
        thr = np.maximum(profile.penetration_floor_m, scaled) + facts.initial_overlap
        return cls(thr, float(thr.min()) if thr.size else 0.0, facts.same_tree,
                   facts.geom_names)


def penetration_ratios(cur: Snapshot, cfg: PenetrationConfig) -> NDArray[np.float64]:
    """depth / threshold for each active contact."""
    g = cur.contact_geom
    return cur.contact_depth / cfg.threshold[g[:, 0], g[:, 1]]


def penetration(
    prev: Snapshot | None, cur: Snapshot, action: object, cfg: PenetrationConfig
) -> list[Violation]:
    if cur.max_depth <= cfg.min_threshold:
        return []
    depth = cur.contact_depth
    ratio = penetration_ratios(cur, cfg)
    i = int(ratio.argmax())
    worst = float(ratio[i])
    if not worst > 1.0:
        return []
    g1, g2 = (int(x) for x in cur.contact_geom[i])
    thr = float(cfg.threshold[g1, g2])
    kind = "self-contact" if cfg.same_tree[g1, g2] else "contact"
    return [Violation(
        detector=PENETRATION,
        frame=cur.frame,
        severity=worst,
        message=(f"{kind} {cfg.geom_names[g1]}/{cfg.geom_names[g2]} penetrates "
                 f"{depth[i] * 1000:.1f} mm beyond margin (threshold {thr * 1000:.1f} mm)"),
        evidence={"depth_m": float(depth[i]), "threshold_m": thr, "geoms": [g1, g2],
                  "geom_names": [cfg.geom_names[g1], cfg.geom_names[g2]],
                  "self_contact": bool(cfg.same_tree[g1, g2]),
                  "contacts_over": int((ratio > 1.0).sum())},
    )]

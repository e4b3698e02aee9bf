"""penetration: contact depth beyond a threshold scaled to the geoms in contact."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from detectors.findings import PENETRATION, Violation
from detectors.model_facts import ModelFacts
from detectors.profile import Profile
from detectors.snapshot import Snapshot

GROUND, SOLID, SELF = 0, 1, 2
CATEGORY_NAMES = ("ground contact", "contact", "self-contact")


def pair_sizes(facts: ModelFacts) -> tuple[NDArray[np.float64], NDArray[np.int8]]:
    """(depth scale, category) for every geom pair.

    Two solids: the sum of their half-extents, the depth at which the contact normal flips
    and MuJoCo starts pushing one geom out through the far side of the other. A solid on a
    half-space (plane, height field): the solid's own half-extent, a depth of one half-extent
    being a body sunk to its core. Self-contacts are solids in one kinematic tree, held apart
    by its joints rather than by their surfaces: their size is the sum of the two bounding
    radii, since soft self-contacts on contact-rich models pierce thin parts (a wing membrane,
    a finger pad) in clean running, and only geoms sunk wholly into each other are a fault.
    """
    t = facts.geom_thickness
    t1, t2 = t[:, None], t[None, :]
    ground = ~np.isfinite(t1) | ~np.isfinite(t2)
    r = facts.geom_rbound
    with np.errstate(invalid="ignore"):
        solid_size = np.where(facts.same_tree, r[:, None] + r[None, :], t1 + t2)
        ground_size = np.where(np.isfinite(t1), t1, t2)
    size = np.where(ground, ground_size, solid_size)
    size = np.where(np.isfinite(size), size, 0.0)  # plane on plane: never in contact
    category = np.where(ground, GROUND, np.where(facts.same_tree, SELF, SOLID)).astype(np.int8)
    return size, category


@dataclass(frozen=True, eq=False)
class PenetrationConfig:
    """threshold[g1, g2] = max(floor, scale[category] * pair size, soft allowance) + overlap
    at qpos0.

    Scaling to the geoms in contact makes one scale mean the same on every model (see
    pair_sizes). Each category has its own scale: a thin wall lets a fast ball in deep before
    it bounces, while a body sunk into the floor has nothing to flip it out. The soft
    allowance is how deep MuJoCo's soft contact lets a body go before it pushes back: the
    profile's soft speed times the pair's contact time constant (ModelFacts.contact_time), so
    that small geoms on heavy, fast robots (feet, shanks, finger pads) are judged by what
    their contacts do, not by their own size. Passing through a thin geom is tunnelling's to
    see. Overlap present at the reference pose is what the model lets overlap, and is
    allowed. Severity is depth / threshold: a contact just over it is a marginal finding, a
    teleport several times over a gross one.
    """

    threshold: NDArray[np.float64]
    min_threshold: float
    category: NDArray[np.int8]
    geom_labels: tuple[str, ...]

    @classmethod
    def build(cls, facts: ModelFacts, profile: Profile) -> PenetrationConfig:
        size, category = pair_sizes(facts)
        scales = np.array([profile.penetration_ground_scale, profile.penetration_solid_scale,
                           profile.penetration_self_scale])
        soft = profile.penetration_soft_speed * facts.units_per_metre * facts.contact_time
        thr = np.maximum(np.maximum(profile.penetration_floor_m, scales[category] * size), soft)
        thr = thr + facts.initial_overlap
        # Only pairs that can ever touch matter for the quick "nothing is deep enough" test.
        reachable = thr[facts.collide]
        floor = float(reachable.min()) if reachable.size else float("inf")
        return cls(thr, floor, category, facts.geom_labels)


def penetration_ratios(
    cur: Snapshot, cfg: PenetrationConfig
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int32]]:
    """(depth / threshold, depth, geom pairs) for each kept active contact."""
    depth, g = cur.active_contacts
    return depth / cfg.threshold[g[:, 0], g[:, 1]], depth, g


def penetration(
    prev: Snapshot | None, cur: Snapshot, action: object, cfg: PenetrationConfig
) -> list[Violation]:
    if cur.max_depth <= cfg.min_threshold:
        return []
    ratio, depth, geoms = penetration_ratios(cur, cfg)
    if not ratio.size:
        return []
    i = int(ratio.argmax())
    worst = float(ratio[i])
    if not worst > 1.0:
        return []
    g1, g2 = (int(x) for x in geoms[i])
    thr = float(cfg.threshold[g1, g2])
    kind = CATEGORY_NAMES[int(cfg.category[g1, g2])]
    return [Violation(
        detector=PENETRATION,
        frame=cur.frame,
        severity=worst,
        message=(f"{kind}: {cfg.geom_labels[g1]} and {cfg.geom_labels[g2]} overlap "
                 f"{depth[i] * 1000:.1f} mm beyond margin (threshold {thr * 1000:.1f} mm)"),
        evidence={"depth_m": float(depth[i]), "threshold_m": thr, "geoms": [g1, g2],
                  "geom_labels": [cfg.geom_labels[g1], cfg.geom_labels[g2]],
                  "category": kind,
                  "contacts_over": int((ratio > 1.0).sum())},
    )]

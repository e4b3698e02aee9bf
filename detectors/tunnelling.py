"""tunnelling: a geom whose centre's path between two snapshots crosses a geom it can collide
with (it went through the other geom, or ended inside it).

Geom centres, not body origins, are followed: a body's origin may sit outside its own geoms
(Humanoid's feet: 2.5 cm below the sphere), and a centre is always inside its geom. The path
runs from the centre's position at the end of the previous step to its position at the end
of this one (the snapshots hold end-of-step poses), and it is tested in the other geom's own
frame, start and end each against that geom's pose at the same instant: two moving limbs are
judged by their relative motion.

Two cheap prefilters decide when anything is cast: a centre can only pass through a geom if
it moved farther than that geom is thick (twice the thinnest half-extent among its
candidates), whatever its own size or its acceleration, and it can only end inside a geom if
its contact, plus how far it moved in the step (MuJoCo's contact list is a substep old, a
whole step at frame_skip 1), is as deep as its own half-extent (soft contact letting it sink
in). A crossing counts when the centre went on past the surface by at least half the other
geom's half-extent (halfway to its core, from where MuJoCo may push it out the far side; a
millimetre geom grazing into a thick one does not), which a centre that passed clean through
always has. Models whose soft contacts let a centre sink into another geom in clean running
(Pusher's wrist into the object) get a calibrated `tunnelling_sink_scale` > 1 on that
distance. By default only pairs from different kinematic trees are candidates
(Profile.tunnelling_self).
Planes and height fields are half-spaces that nothing jumps over: how deep a body goes into
them is the penetration detector's measure. Geoms without a ray query (sdf) are never
candidates (detectors/rays.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from detectors.findings import TUNNELLING, Violation
from detectors.model_facts import ModelFacts
from detectors.profile import Profile
from detectors.rays import RayCaster
from detectors.snapshot import Snapshot

_NONE = np.zeros(0, dtype=np.intp)


@dataclass(frozen=True, eq=False)
class TunnellingConfig:
    jump_sq: NDArray[np.float64]  # per geom: squared displacement that triggers a check
    # Per coordinate of the flat geom positions, 1 / jump_sq of its geom: a geom that moved
    # farther than its trigger has a coordinate whose weighted square exceeds 1/3.
    inv_jump_sq: NDArray[np.float64]
    positions: slice  # where Snapshot.flat holds the geom centres
    orientations: slice  # and the geom orientations
    min_thickness: float  # no contact shallower than this is deep for any movable geom
    geom_thickness: NDArray[np.float64]
    enter_depth: NDArray[np.float64]  # geom x geom: contact depth from which g1 may be in g2
    pass_depth: NDArray[np.float64]  # per geom h: how far past h's surface a crossing goes
    movable: NDArray[np.bool_]
    candidate: NDArray[np.bool_]  # geom x geom: can g1's centre be tested against g2
    candidates: tuple[NDArray[np.int32], ...]
    geom_labels: tuple[str, ...]
    rbound: NDArray[np.float64]  # bounding-sphere radius per geom

    @classmethod
    def build(cls, facts: ModelFacts, profile: Profile) -> TunnellingConfig:
        thick = facts.geom_thickness
        solid = facts.geom_castable & np.isfinite(thick)
        pairs = facts.collide & solid[None, :]
        if not profile.tunnelling_self:
            pairs = pairs & ~facts.same_tree
        candidates = tuple(np.flatnonzero(pairs[g]).astype(np.int32)
                           for g in range(facts.ngeom))
        active = facts.geom_movable & np.array([c.size > 0 for c in candidates], dtype=bool)
        # To pass through h, g's centre must cover at least h's thickness in the step.
        jump = np.array([2.0 * float(thick[c].min()) if c.size else np.inf
                         for c in candidates])
        jump_sq = np.where(active, jump**2, np.inf)
        cut = facts.layout
        pairs &= active[:, None]
        enter = np.where(pairs, thick[:, None], np.inf)
        # Contacts are a substep old: copy those within half a half-extent of entering too.
        floor = 0.5 * float(enter.min()) if enter.size else np.inf
        return cls(jump_sq, np.repeat(1.0 / jump_sq, 3), slice(cut[7], cut[8]),
                   slice(cut[8], cut[9]), floor, thick, enter,
                   profile.tunnelling_sink_scale * pass_depths(facts), active, pairs,
                   candidates, facts.geom_labels, facts.geom_rbound)


def pass_depths(facts: ModelFacts) -> NDArray[np.float64]:
    """Per geom h: how far past h's surface a centre must go for a crossing (unscaled)."""
    return 0.5 * facts.geom_thickness


def geoms_to_check(prev: Snapshot, cur: Snapshot, cfg: TunnellingConfig) -> NDArray[np.intp]:
    moved = cur.flat[cfg.positions] - prev.flat[cfg.positions]
    moved *= moved
    if (moved * cfg.inv_jump_sq).max() > 1.0 / 3.0:  # see DetectorSuite.clean_at_a_glance
        check = moved.reshape(-1, 3).sum(axis=1) > cfg.jump_sq
    elif cur.max_depth >= cfg.min_thickness:
        check = np.zeros(len(cfg.jump_sq), dtype=bool)
    else:
        return _NONE
    if cur.max_depth >= cfg.min_thickness:
        depth, geom = cur.active_contacts
        g1, g2 = geom[:, 0], geom[:, 1]
        step = np.sqrt(moved.reshape(-1, 3).sum(axis=1))
        check[g1[depth + step[g1] >= cfg.enter_depth[g1, g2]]] = True
        check[g2[depth + step[g2] >= cfg.enter_depth[g2, g1]]] = True
    check &= cfg.movable
    return np.flatnonzero(check)


def tunnelling(
    prev: Snapshot | None, cur: Snapshot, action: object, cfg: TunnellingConfig,
    rays: RayCaster,
) -> list[Violation]:
    if prev is None:
        return []
    check = geoms_to_check(prev, cur, cfg)
    if not check.size:
        return []
    pos0, mat0 = prev.geom_pos, prev.geom_mat
    pos1, mat1 = cur.geom_pos, cur.geom_mat
    _, touching = cur.active_contacts
    distance = np.sqrt(((pos1[check] - pos0[check]) ** 2).sum(axis=1))
    # Only geoms it could have jumped clean over (thinner than the move), or that it touches
    # now (it may have sunk into them), can have been crossed: (checked geom, candidate).
    eligible = cfg.candidate[check] & (2.0 * cfg.geom_thickness[None, :] < distance[:, None])
    if touching.size:
        rows = {int(g): i for i, g in enumerate(check)}
        for g1, g2 in touching:
            for g, h in ((int(g1), int(g2)), (int(g2), int(g1))):
                if g in rows and cfg.candidate[g, h]:
                    eligible[rows[g], h] = True
    best: dict[int, tuple[float, int]] = {}
    rows, others = np.nonzero(eligible)
    if rows.size:
        movers = check[rows]
        # All (mover, candidate) paths at once, each in the candidate's own frame: where the
        # centre was relative to it, and where it is now. A path that stays outside the
        # candidate's bounding sphere cannot meet its surface, and casts nothing.
        a = np.einsum("kji,kj->ki", mat0[others].reshape(-1, 3, 3), pos0[movers] - pos0[others])
        b = np.einsum("kji,kj->ki", mat1[others].reshape(-1, 3, 3), pos1[movers] - pos1[others])
        ab = b - a
        t = np.clip(-np.einsum("ki,ki->k", a, ab) / np.maximum(
            np.einsum("ki,ki->k", ab, ab), 1e-300), 0.0, 1.0)
        near = a + t[:, None] * ab
        length = np.sqrt(np.einsum("ki,ki->k", ab, ab))
        for k in np.flatnonzero(np.einsum("ki,ki->k", near, near) <= cfg.rbound[others] ** 2):
            h, g = int(others[k]), int(movers[k])
            x = rays.crosses(h, a[k], b[k])
            # on past the surface far enough to be a crossing, not a graze
            if x >= 0.0 and (1.0 - x) * length[k] >= cfg.pass_depth[h] and (
                    g not in best or x < best[g][0]):
                best[g] = (x, h)
    found: list[Violation] = []
    for row, g in enumerate(check):
        if int(g) not in best:
            continue
        fraction, hit = best[int(g)]
        start, end, moved = pos0[g], pos1[g], float(distance[row])
        name, other = cfg.geom_labels[g], cfg.geom_labels[hit]
        found.append(Violation(
            detector=TUNNELLING,
            frame=cur.frame,
            # 1 + how far past the surface the centre went, in units of its own half-extent.
            severity=1.0 + max((1.0 - fraction) * moved / cfg.geom_thickness[g], 1e-9),
            message=(f"{name} moved {moved:.4f} m and its centre's path crossed {other} "
                     f"at {fraction:.0%} of the step"),
            evidence={"geom": int(g), "geom_label": name, "other": hit, "other_label": other,
                      "fraction": fraction, "start": start, "end": end, "distance_m": moved,
                      "past_surface_m": (1.0 - fraction) * moved,
                      "pass_depth_m": float(cfg.pass_depth[hit])},
        ))
    return found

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
whole step at frame_skip 1), is as deep as its own half-extent plus the pass depth below
(soft contact letting it sink in). A crossing counts when the centre went on past the
surface, or ended inside, by at least half the other geom's half-extent (halfway to its
core, from where MuJoCo may push it out the far side; a millimetre geom grazing into a thick
one does not), which a centre that passed clean through always has. Models whose soft
contacts let a centre sink into another geom in clean running (Pusher's wrist into the
object) get a calibrated `tunnelling_sink_scale` > 1 on that distance. By default only
pairs from different kinematic trees are candidates (Profile.tunnelling_self).
Planes and height fields are half-spaces that nothing jumps over: how deep a body goes into
them is the penetration detector's measure. Geoms without a ray query (sdf) are never
candidates (detectors/rays.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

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
    min_thickness: float  # contacts shallower than this cannot matter (lag allowed for)
    min_enter: float  # the shallowest contact depth at which a centre may be inside
    geom_thickness: NDArray[np.float64]
    enter_depth: NDArray[np.float64]  # geom x geom: contact depth from which g1 may be in g2
    pass_depth: NDArray[np.float64]  # per geom h: how far past h's surface a crossing goes
    movable: NDArray[np.bool_]
    candidate: NDArray[np.bool_]  # geom x geom: can g1's centre be tested against g2
    candidate_ptr: NDArray[np.intp]  # the same as rows of a sparse matrix: g's candidates
    candidate_idx: NDArray[np.intp]  # are candidate_idx[candidate_ptr[g]:candidate_ptr[g+1]]
    geom_labels: tuple[str, ...]
    rbound: NDArray[np.float64]  # per geom: bounding-sphere radius
    box_centre: NDArray[np.float64]  # per geom: its bounding box in its own frame, (n, 3)
    box_half: NDArray[np.float64]

    @classmethod
    def build(cls, facts: ModelFacts, profile: Profile) -> TunnellingConfig:
        thick = facts.geom_thickness
        solid = facts.geom_castable & np.isfinite(thick)
        pairs = facts.collide & solid[None, :]
        if not profile.tunnelling_self:
            pairs = pairs & ~facts.same_tree
        candidates = [np.flatnonzero(pairs[g]) for g in range(facts.ngeom)]
        active = facts.geom_movable & np.array([c.size > 0 for c in candidates], dtype=bool)
        candidates = [c if active[g] else c[:0] for g, c in enumerate(candidates)]
        # To pass through h, g's centre must cover at least h's thickness in the step.
        jump = np.array([2.0 * float(thick[c].min()) if c.size else np.inf
                         for c in candidates])
        jump_sq = np.where(active, jump**2, np.inf)
        cut = facts.layout
        pairs &= active[:, None]
        passing = profile.tunnelling_sink_scale * pass_depths(facts)
        # g's centre can be `passing` inside h once the contact is that much deeper than g's
        # own half-extent
        enter = np.where(pairs, thick[:, None] + passing[None, :], np.inf)
        # Contacts are a substep old: copy those within half a half-extent of entering too.
        min_enter = float(enter.min()) if enter.size else np.inf
        floor = 0.5 * min_enter
        ptr = np.concatenate(([0], np.cumsum([c.size for c in candidates]))).astype(np.intp)
        idx = (np.concatenate(candidates) if candidates else np.zeros(0)).astype(np.intp)
        return cls(jump_sq, np.repeat(1.0 / jump_sq, 3), slice(cut[7], cut[8]),
                   slice(cut[8], cut[9]), floor, min_enter, thick, enter, passing, active,
                   pairs, ptr,
                   idx, facts.geom_labels, facts.geom_rbound, facts.geom_box[:, :3],
                   facts.geom_box[:, 3:])


def pass_depths(facts: ModelFacts) -> NDArray[np.float64]:
    """Per geom h: how far past h's surface a centre must go for a crossing (unscaled)."""
    return 0.5 * facts.geom_thickness


def _meets_box(a: NDArray[np.float64], b: NDArray[np.float64], half: NDArray[np.float64]
               ) -> NDArray[np.bool_]:
    """Per row: does the segment a -> b meet the box |x| <= half (slab test)? A path that
    misses a geom's bounding box cannot meet its surface."""
    d = b - a
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-half - a) / d
        t2 = (half - a) / d
    # an axis the segment does not move along: inside that slab for all t, or never
    still = d == 0.0
    inside = np.abs(a) <= half
    lo = np.where(still, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    hi = np.where(still, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    enter, leave = lo.max(axis=1), hi.min(axis=1)
    return (enter <= leave) & (leave >= 0.0) & (enter <= 1.0)


class Paths(NamedTuple):
    """The (mover, candidate) pairs whose centre path comes within the candidate's bounding
    sphere, with the path's ends in the candidate's own frame."""

    movers: NDArray[np.intp]
    others: NDArray[np.intp]
    start: NDArray[np.float64]  # (k, 3)
    end: NDArray[np.float64]


def _jump_pairs(moved_sq: NDArray[np.float64], cfg: TunnellingConfig
                ) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """(mover, candidate) for every geom that moved farther than a candidate is thick."""
    movers = np.flatnonzero(moved_sq > cfg.jump_sq)
    if not movers.size:
        return _NONE, _NONE
    lo, hi = cfg.candidate_ptr[movers], cfg.candidate_ptr[movers + 1]
    count = hi - lo
    # the candidates of each mover, one flat array (CSR rows gathered without a loop)
    flat = np.repeat(lo - np.cumsum(count) + count, count) + np.arange(int(count.sum()))
    others = cfg.candidate_idx[flat]
    rows = np.repeat(movers, count)
    thin = 4.0 * cfg.geom_thickness[others] ** 2 < moved_sq[rows]
    return rows[thin], others[thin]


def _contact_pairs(moved_sq: NDArray[np.float64], cur: Snapshot, cfg: TunnellingConfig
                   ) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """(mover, candidate) for every contact deep enough for the mover's centre to be in."""
    depth, geom = cur.active_contacts
    if not depth.size:
        return _NONE, _NONE
    g = np.concatenate((geom[:, 0], geom[:, 1]))
    h = np.concatenate((geom[:, 1], geom[:, 0]))
    # MuJoCo's contact list is a substep old: the step's move makes up for the lag
    deep = np.concatenate((depth, depth)) + np.sqrt(moved_sq[g]) >= cfg.enter_depth[g, h]
    if not deep.any():
        return _NONE, _NONE
    return g[deep], h[deep]


def paths_to_cast(prev: Snapshot, cur: Snapshot, cfg: TunnellingConfig) -> Paths | None:
    """What a ray must decide, or None when no centre can have crossed anything."""
    pos0, pos1 = prev.geom_pos, cur.geom_pos
    moved = pos1 - pos0
    moved_sq = (moved * moved).sum(axis=1)
    movers, others = _jump_pairs(moved_sq, cfg)
    if cur.max_depth >= cfg.min_thickness and (
            cur.max_depth + math.sqrt(float(moved_sq.max())) >= cfg.min_enter):
        sunk, into = _contact_pairs(moved_sq, cur, cfg)
        if sunk.size:
            movers, others = np.concatenate((movers, sunk)), np.concatenate((others, into))
    if not movers.size:
        return None
    # Broad phase, in world coordinates: the centre path must come within the candidate's
    # bounding sphere, widened by how far the candidate itself moved (distances do not
    # depend on the frame, and a path between two points within r + its move of a centre
    # that moved that much is all the narrow phase can accept).
    rel0 = pos0[movers] - pos0[others]
    rel1 = pos1[movers] - pos1[others]
    d = rel1 - rel0
    t = np.clip(-(rel0 * d).sum(axis=1) / np.maximum((d * d).sum(axis=1), 1e-300), 0.0, 1.0)
    near = rel0 + t[:, None] * d
    reach = cfg.rbound[others] + np.sqrt(moved_sq[others])
    keep = np.flatnonzero((near * near).sum(axis=1) <= reach * reach)
    if not keep.size:
        return None
    movers, others = movers[keep], others[keep]
    mat0, mat1 = prev.geom_mat, cur.geom_mat
    # All paths at once, each in the candidate's own frame: where the centre was relative to
    # it, and where it is now (row vector times rotation = R^T p). A path that stays outside
    # the candidate's bounding sphere cannot meet its surface.
    a = np.matmul((pos0[movers] - pos0[others])[:, None, :],
                  mat0[others].reshape(-1, 3, 3))[:, 0, :]
    b = np.matmul((pos1[movers] - pos1[others])[:, None, :],
                  mat1[others].reshape(-1, 3, 3))[:, 0, :]
    close = np.flatnonzero(_meets_box(a - cfg.box_centre[others], b - cfg.box_centre[others],
                                      cfg.box_half[others]))
    if not close.size:
        return None
    return Paths(movers[close], others[close], a[close], b[close])


def tunnelling(
    prev: Snapshot | None, cur: Snapshot, action: object, cfg: TunnellingConfig,
    rays: RayCaster, paths: Paths | None = None,
) -> list[Violation]:
    """`paths`: what paths_to_cast already found for this (prev, cur), if it was asked."""
    if prev is None:
        return []
    if paths is None:
        paths = paths_to_cast(prev, cur, cfg)
    if paths is None:
        return []
    best: dict[int, tuple[float, int, float]] = {}
    length = np.sqrt(((paths.end - paths.start) ** 2).sum(axis=1))
    for k, (g, h) in enumerate(zip(paths.movers.tolist(), paths.others.tolist(), strict=True)):
        x = rays.crosses(h, paths.start[k], paths.end[k])
        # on past the surface far enough to be a crossing, not a graze; or ended deep
        # inside, however slowly it crept in
        if x >= 0.0 and (1.0 - x) * length[k] >= cfg.pass_depth[h]:
            past = (1.0 - x) * float(length[k])
        elif rays.depth_inside(h, paths.end[k]) >= cfg.pass_depth[h]:
            x, past = 1.0, rays.depth_inside(h, paths.end[k])
        else:
            continue
        if g not in best or x < best[g][0]:
            best[g] = (x, h, past)
    pos0, pos1 = prev.geom_pos, cur.geom_pos
    found: list[Violation] = []
    for g in sorted(best):
        fraction, hit, past = best[g]
        start, end = pos0[g], pos1[g]
        moved = float(np.linalg.norm(end - start))
        name, other = cfg.geom_labels[g], cfg.geom_labels[hit]
        found.append(Violation(
            detector=TUNNELLING,
            frame=cur.frame,
            # how far past the surface the centre went, in units of the crossing's pass depth
            severity=max(past / float(cfg.pass_depth[hit]), 1.0 + 1e-9),
            message=(f"{name} moved {moved:.4f} m and its centre's path crossed {other} "
                     f"at {fraction:.0%} of the step, ending {past * 1000:.1f} mm past its "
                     "surface" if fraction < 1.0 else
                     f"{name} moved {moved:.4f} m and its centre ended {past * 1000:.1f} mm "
                     f"inside {other}"),
            evidence={"geom": int(g), "geom_label": name, "other": hit, "other_label": other,
                      "fraction": fraction, "start": start, "end": end, "distance_m": moved,
                      "past_surface_m": past,
                      "pass_depth_m": float(cfg.pass_depth[hit])},
        ))
    return found

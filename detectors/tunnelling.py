"""tunnelling: a geom whose centre's path between two snapshots crosses a geom it can collide
with (it went through the other geom, or ended inside it).

Geom centres, not body origins, are followed: a body's origin may sit outside its own geoms
(Humanoid's feet: 2.5 cm below the sphere), and a centre is always inside its geom. The path
runs from the centre's previous position to its position at the end of the step (the
snapshot's kinematics lag one substep, so a crossing in the last substep would otherwise be
seen a step late), and it is tested in the other geom's own frame, start and end each against
that geom's pose at the same instant: two moving limbs are judged by their relative motion.

Two cheap prefilters decide when anything is cast: a centre can only jump clean over a geom
if it moved farther than that geom is thick plus its own half-extent (twice the thinnest solid
half-extent among its candidates, plus its own), and it can only end inside a geom if its
contact is at least as deep as its own half-extent (soft contact letting it sink through).
Models whose soft contacts let a centre sink into another geom in clean running (Pusher's
wrist into the object) get a calibrated `tunnelling_sink_scale` > 1 on that half-extent.
Half-spaces cannot be jumped over.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from detectors.findings import TUNNELLING, Violation
from detectors.model_facts import ModelFacts
from detectors.profile import Profile
from detectors.snapshot import RayCaster, Snapshot, snapshot_layout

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
    sink_depth: NDArray[np.float64]  # per geom: contact depth from which a sink is checked
    movable: NDArray[np.bool_]
    candidates: tuple[NDArray[np.int32], ...]
    geom_names: tuple[str, ...]
    body_names: tuple[str, ...]
    geom_body: NDArray[np.int32]

    @classmethod
    def build(cls, facts: ModelFacts, profile: Profile) -> TunnellingConfig:
        thick = facts.geom_thickness
        candidates = tuple(np.flatnonzero(facts.collide[g]).astype(np.int32)
                           for g in range(facts.ngeom))
        active = facts.geom_movable & np.array([c.size > 0 for c in candidates], dtype=bool)
        # To cross h with no contact at either end, g's centre must cover h's thickness plus
        # its own half-extent on the way in (a centre that ends inside h sinks: see above).
        jump = np.array([2.0 * float(thick[c].min()) + thick[g] if c.size else np.inf
                         for g, c in enumerate(candidates)])
        jump_sq = np.where(active, jump**2, np.inf)
        cut = snapshot_layout(facts.nq, facts.nv, facts.na, facts.nu, facts.nbody, facts.ngeom)
        sink = profile.tunnelling_sink_scale * thick
        mine = sink[active & np.isfinite(sink)]
        return cls(jump_sq, np.repeat(1.0 / jump_sq, 3), slice(cut[7], cut[8]),
                   slice(cut[8], cut[9]), float(mine.min()) if mine.size else np.inf, thick,
                   sink, active, candidates, facts.geom_names, facts.body_names, facts.geom_body)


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
        deep = depth[:, None] >= cfg.sink_depth[geom]
        if deep.any():
            check[geom[deep]] = True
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
    found: list[Violation] = []
    pos0, mat0 = prev.geom_pos, prev.geom_mat
    pos1, mat1 = rays.end_of_step_poses(cur.frame)
    _, touching = cur.active_contacts
    thick = cfg.geom_thickness
    for g in check:
        start, end = pos0[g], pos1[g]
        distance = float(np.linalg.norm(end - start))
        # Only geoms it could have jumped clean over (thinner than the move), or that it
        # touches now (it may have sunk into them), can have been crossed.
        candidates = cfg.candidates[g]
        partners = touching[(touching == g).any(axis=1)].ravel()
        candidates = candidates[(2.0 * thick[candidates] < distance)
                                | np.isin(candidates, partners)]
        best, hit = -1.0, -1
        for h in candidates:
            # the path in h's frame: where g's centre was relative to h, and where it is now
            a = mat0[h].reshape(3, 3).T @ (start - pos0[h])
            b = mat1[h].reshape(3, 3).T @ (end - pos1[h])
            x = rays.crosses(int(h), a, b)
            if x >= 0.0 and (hit < 0 or x < best):
                best, hit = x, int(h)
        if hit < 0:
            continue
        name, other = cfg.geom_names[g], cfg.geom_names[hit]
        body = cfg.body_names[cfg.geom_body[g]]
        found.append(Violation(
            detector=TUNNELLING,
            frame=cur.frame,
            # 1 + how far past the surface the centre went, in units of its own half-extent.
            severity=1.0 + max((1.0 - best) * distance / cfg.geom_thickness[g], 1e-9),
            message=(f"geom {name} (body {body}) moved {distance:.4f} m and its centre's path "
                     f"crossed geom {other} at {best:.0%} of the step"),
            evidence={"geom": int(g), "geom_name": name, "body_name": body, "other": hit,
                      "other_name": other, "fraction": best, "start": start, "end": end,
                      "distance_m": distance},
        ))
    return found

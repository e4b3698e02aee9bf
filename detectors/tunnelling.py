"""tunnelling: a body whose path between two snapshots crosses a geom it can collide with.

The ray runs from the body's previous position to its current one; a crossing of a collidable
geom's surface means the body went through the geom or ended inside it. Two cheap prefilters
decide when rays are cast: a body's centre can only jump clean over a geom if it moved more
than that geom's thickness (twice the thinnest solid half-extent among the geoms it can
collide with), and it can only end inside a geom if its contact is at least as deep as its
own half-extent (soft contact letting it sink through). Half-spaces cannot be jumped over.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from detectors.findings import TUNNELLING, Violation
from detectors.profile import Profile
from detectors.snapshot import ModelFacts, RayCaster, Snapshot, snapshot_layout

_NONE = np.zeros(0, dtype=np.intp)


@dataclass(frozen=True, eq=False)
class TunnellingConfig:
    move_sq: NDArray[np.float64]  # squared displacement that triggers rays, per body
    # Per coordinate of the flat body positions, 1 / move_sq of its body: a body that moved
    # farther than its trigger has a coordinate whose weighted square exceeds 1/3.
    inv_move_sq: NDArray[np.float64]
    positions: slice  # where Snapshot.flat holds the body positions
    min_thickness: float  # no contact shallower than this is deep for any geom
    body_size: NDArray[np.float64]
    geom_thickness: NDArray[np.float64]
    geom_body: NDArray[np.int32]
    candidates: tuple[NDArray[np.int32], ...]
    body_names: tuple[str, ...]
    geom_names: tuple[str, ...]

    @classmethod
    def build(cls, facts: ModelFacts, profile: Profile) -> TunnellingConfig:
        thick = facts.geom_thickness
        jump = np.array([2.0 * float(thick[c].min()) if c.size else np.inf
                         for c in facts.body_candidates])
        jump[0] = np.inf  # the world body never moves
        move_sq = jump**2
        inv = np.repeat(1.0 / move_sq, 3)
        where = slice(snapshot_layout(facts.nq, facts.nv, facts.na, facts.nu)[-1], None)
        finite = facts.geom_thickness[np.isfinite(facts.geom_thickness)]
        min_thick = float(finite.min()) if finite.size else np.inf
        return cls(move_sq, inv, where, min_thick, facts.body_size, facts.geom_thickness,
                   facts.geom_body, facts.body_candidates, facts.body_names, facts.geom_names)


def bodies_to_check(prev: Snapshot, cur: Snapshot, cfg: TunnellingConfig) -> NDArray[np.intp]:
    disp = cur.flat[cfg.positions] - prev.flat[cfg.positions]
    disp *= disp
    if (disp * cfg.inv_move_sq).max() > 1.0 / 3.0:  # see DetectorSuite.clean_at_a_glance
        moved = disp.reshape(-1, 3).sum(axis=1) > cfg.move_sq
    elif cur.max_depth > cfg.min_thickness:
        moved = np.zeros(len(cfg.move_sq), dtype=bool)
    else:
        return _NONE
    if cur.max_depth > cfg.min_thickness:
        depth, geom = cur.active_contacts
        deep = depth[:, None] >= cfg.geom_thickness[geom]
        if deep.any():
            moved[cfg.geom_body[geom[deep]]] = True
            moved[0] = False
    return np.flatnonzero(moved)


def tunnelling(
    prev: Snapshot | None, cur: Snapshot, action: object, cfg: TunnellingConfig,
    rays: RayCaster,
) -> list[Violation]:
    if prev is None:
        return []
    found: list[Violation] = []
    check = bodies_to_check(prev, cur, cfg)
    if not check.size:
        return found
    before, after = prev.body_pos, cur.body_pos
    for b in check:
        start, end = before[b], after[b]
        moved = float(np.linalg.norm(end - start))
        if moved == 0.0:  # a static body in deep contact: the other body is the one to check
            continue
        geom, fraction = rays.first_hit(start, end, cfg.candidates[b])
        if geom < 0:
            continue
        found.append(Violation(
            detector=TUNNELLING,
            frame=cur.frame,
            # 1 + how far past the surface the body went, in units of its own half-extent.
            severity=1.0 + max((1.0 - fraction) * moved / cfg.body_size[b], 1e-9),
            message=(f"body {cfg.body_names[b]} moved {moved:.4f} m and its path crossed geom "
                     f"{cfg.geom_names[geom]} at {fraction:.0%} of the step"),
            evidence={"body": int(b), "body_name": cfg.body_names[b], "geom": geom,
                      "geom_name": cfg.geom_names[geom], "fraction": fraction,
                      "start": start, "end": end, "distance_m": moved},
        ))
    return found

"""tunnelling: a body whose path between two snapshots crosses a geom it can collide with.

A body can only skip past a geom without touching it if it moved more than its own diameter
in one step, so rays are cast only for such bodies, and for bodies whose contact is deeper than
their own half-extent (soft contact letting them sink through). The ray runs from the body's
previous position to its current one; a crossing of a collidable geom's surface means the body
went through the geom or ended inside it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from detectors.findings import TUNNELLING, Violation
from detectors.profile import Profile
from detectors.snapshot import ModelFacts, RayCaster, Snapshot


_NONE = np.zeros(0, dtype=np.intp)


@dataclass(frozen=True, eq=False)
class TunnellingConfig:
    move_sq: NDArray[np.float64]  # squared displacement that triggers rays, per body
    quick_sq: float  # min(move_sq) / 3: below it on every coordinate, no body can trigger
    min_thickness: float  # no contact shallower than this is deep for any geom
    body_size: NDArray[np.float64]
    geom_thickness: NDArray[np.float64]
    geom_body: NDArray[np.int32]
    candidates: tuple[NDArray[np.int32], ...]
    body_names: tuple[str, ...]
    geom_names: tuple[str, ...]

    @classmethod
    def build(cls, facts: ModelFacts, profile: Profile) -> TunnellingConfig:
        diameter = 2.0 * facts.body_size
        movable = np.array([c.size > 0 for c in facts.body_candidates])
        movable[0] = False  # the world body never moves
        move_sq = np.where(movable, diameter**2, np.inf)
        quick = float(move_sq.min()) / 3.0 if move_sq.size else np.inf
        finite = facts.geom_thickness[np.isfinite(facts.geom_thickness)]
        min_thick = float(finite.min()) if finite.size else np.inf
        return cls(move_sq, quick, min_thick, facts.body_size, facts.geom_thickness, facts.geom_body, facts.body_candidates,
                   facts.body_names, facts.geom_names)


def bodies_to_check(prev: Snapshot, cur: Snapshot, cfg: TunnellingConfig) -> NDArray[np.intp]:
    disp = cur.body_pos - prev.body_pos
    disp *= disp
    if disp.max() > cfg.quick_sq:
        moved = disp.sum(axis=1) > cfg.move_sq
    elif cur.max_depth > cfg.min_thickness:
        moved = np.zeros(len(disp), dtype=bool)
    else:
        return _NONE
    if cur.max_depth > cfg.min_thickness:
        geom = cur.contact_geom
        deep = cur.contact_depth[:, None] > cfg.geom_thickness[geom]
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
    for b in bodies_to_check(prev, cur, cfg):
        start, end = prev.body_pos[b], cur.body_pos[b]
        geom, fraction = rays.first_hit(start, end, cfg.candidates[b])
        if geom < 0:
            continue
        moved = float(np.linalg.norm(end - start))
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

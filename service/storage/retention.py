"""The retention budget: how much Storage may keep, and what goes first."""

from __future__ import annotations

from typing import TYPE_CHECKING

from service.storage import capsules

if TYPE_CHECKING:
    from service.storage.store import Storage


def enforce_retention(st: Storage, budget: int, capsule_max: int) -> None:
    """Keep the newest `capsule_max` capsules within their share of the budget
    (service/storage/capsules.py); then drop the oldest checkpoints (never the newest) and the
    blocks and weight snapshots only they needed, until the stored bytes fit the budget."""
    capsules.trim(st, capsule_max, budget)
    doomed: list[int] = []
    frames = sorted(st.checkpoints)
    total = st.total_bytes()
    while total > budget and len(frames) - len(doomed) > 1:
        doomed.append(frames[len(doomed)])
        total -= st.checkpoints[doomed[-1]].file.bytes
    if not doomed:
        return
    needed_lo = min(st.checkpoints[f].start for f in frames[len(doomed):])
    blocks = [b for b in st.blocks.values() if b.seq_hi <= needed_lo]
    gone = {b.idx for b in blocks}
    weights = [w for w in st.weights.values() if w.idx in gone]
    paths = [st.checkpoints[f].file.path for f in doomed]
    paths += [b.file.path for b in blocks] + [w.file.path for w in weights]
    run = st.run_id
    with st.forgetting(paths) as db:
        db.run("DELETE FROM checkpoints WHERE run_id=? AND frame<=?", (run, doomed[-1]))
        db.run("DELETE FROM blocks WHERE run_id=? AND seq_hi<=?", (run, needed_lo))
        for w in weights:
            db.run("DELETE FROM weights WHERE run_id=? AND idx=?", (run, w.idx))
        kept = [b.frame_lo for b in st.blocks.values() if b.idx not in gone]
        if kept:  # an episode whose beginning is gone can no longer be re-simulated
            db.run("DELETE FROM episodes WHERE run_id=? AND first_frame<?", (run, min(kept)))
    for f in doomed:
        del st.checkpoints[f]
    for b in blocks:
        del st.blocks[b.idx]
    for w in weights:
        del st.weights[w.idx]

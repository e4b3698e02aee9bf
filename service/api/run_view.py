"""A run as the API shows it: the daemon's record (state, error), the worker's live status
(or the last one reported), and the Run store's durable facts (checkpoints, violations)."""

from __future__ import annotations

from service.api.schemas import CheckpointSummary, ReplayWindow, RunOut
from service.api.store_view import StoreView
from service.config import RunConfig
from service.daemon import Daemon
from service.worker_errors import RunNotFound
from service.worker_state import RunRecord


def run_out(daemon: Daemon, store: StoreView, rec: RunRecord,
            restore_counts: dict[str, int] | None = None) -> RunOut:
    row = store.run_row(rec.id)
    if row is None:
        raise RunNotFound(rec.id)
    env_id, config_json, durable_frame = row
    live = daemon.live(rec.id)
    st = live if live is not None else rec.status
    count, oldest, newest, digest = store.checkpoint_summary(rec.id)
    by_detector = {d: n for (_, d), n in store.violation_counts(rec.id).items()}
    window = st.get("replay_window")
    restores = (restore_counts if restore_counts is not None
                else store.restore_counts()).get(rec.id, 0)
    return RunOut(
        id=rec.id, env_id=env_id, state=rec.state, error=rec.error,
        created=rec.created, total_frames=rec.total_frames,
        # without a live worker, the durable frame is the truth (a crash loses the rest)
        frame=int(st["frame"]) if live is not None else durable_frame,
        episodes=st.get("episodes"), updates=st.get("updates"),
        last_return=st.get("last_return"), mean_return=st.get("mean_return"),
        loss=st.get("loss"), epsilon=st.get("epsilon"),
        fps=st.get("fps") if rec.state == "running" else 0.0,
        violations=by_detector, restores=restores,
        replay_window=None if not window else ReplayWindow(
            oldest_frame=window[0], newest_frame=window[1], size=st["replay_size"],
            capacity=st["replay_capacity"]),
        oldest_restorable_frame=oldest,
        checkpoints=CheckpointSummary(count=count, oldest_frame=oldest, newest_frame=newest),
        storage_bytes=store.storage_bytes(rec.id), digest=digest, digest_frame=newest,
        resumed_from=live.get("resumed_from") if live else None,
        config=RunConfig.model_validate_json(config_json))


def run_by_id(daemon: Daemon, store: StoreView, run_id: str) -> RunOut:
    return run_out(daemon, store, daemon.record(run_id))

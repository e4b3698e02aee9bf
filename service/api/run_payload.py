"""A run as the API shows it: the daemon's record (state, error), the worker's live status
(or the last one reported), and the Run store's durable facts (checkpoints, violations)."""

from __future__ import annotations

from dataclasses import asdict

from detectors import DETECTOR_ORDER
from service.api.etag import etag_of
from service.api.schemas import CheckpointSummary, GuardOut, ReplayWindow, RunOut
from service.api.store_queries import StoreView
from service.config import RunConfig
from service.daemon.core import Daemon
from service.daemon.registry import RunRecord
from service.envs import profile_in_use
from service.errors import RunNotFound


def guard_out(config: RunConfig) -> GuardOut | None:
    profile = profile_in_use(config)
    if profile is None:
        return None
    return GuardOut(detectors=list(config.guard_detectors or DETECTOR_ORDER),
                    source=profile.source, profile=asdict(profile))


def run_out(daemon: Daemon, store: StoreView, rec: RunRecord) -> RunOut:
    row = store.run_row(rec.id)
    if row is None:
        raise RunNotFound(rec.id)
    env_id, config_json, durable_frame = row
    live = daemon.live(rec.id)
    st = live if live is not None else rec.status
    count, oldest, newest, digest = store.checkpoint_summary(rec.id)
    by_detector = {d: n for (_, d), n in store.violation_counts(rec.id).items()}
    window = st.get("replay_window")
    restores = store.restore_count(rec.id)
    config = RunConfig.model_validate_json(config_json)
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
        update_impl=st.get("update_impl"),
        update_impl_reason=st.get("update_impl_reason") or None,
        torch_threads=st.get("torch_threads"),
        guard=guard_out(config), config=config)


class RunViews:
    """Run views cached until the daemon's registry or the Run store changes: pollers of an
    unchanged run then cost two integer reads, not a dozen queries."""

    def __init__(self, daemon: Daemon, store: StoreView) -> None:
        self.daemon, self.store = daemon, store
        self._cache: dict[str, tuple[tuple[int, int | None], RunOut, bytes, str]] = {}

    def get(self, run_id: str) -> RunOut:
        return self._entry(run_id)[1]

    def body(self, run_id: str) -> tuple[bytes, str]:
        """The run's JSON and its ETag."""
        _, _, body, tag = self._entry(run_id)
        return body, tag

    def _entry(self, run_id: str) -> tuple[tuple[int, int | None], RunOut, bytes, str]:
        key = (self.daemon.registry.version, self.store.version())
        hit = self._cache.get(run_id)
        if hit is not None and hit[0] == key:
            return hit
        out = run_out(self.daemon, self.store, self.daemon.record(run_id))
        body = out.model_dump_json().encode()
        if len(self._cache) > 10_000:
            self._cache.clear()
        entry = (key, out, body, etag_of(body))
        self._cache[run_id] = entry
        return entry

"""A violation's capsule: its metadata, its file (the states, as a download) and its states
rendered as PNGs and as a GIF clip, on demand and cached (503 where this server cannot
render). Plain `def` routes: they read the store's rows and blobs, and rendering runs in
FastAPI's thread pool."""

from __future__ import annotations

import functools

from fastapi import APIRouter, Path, Response

from service.api.deps import DaemonDep, Read, StoreDep
from service.api.errors import ERROR_RESPONSES
from service.api.schemas import MAX_INT, CapsuleOut
from service.api.store_queries import StoreView
from service.errors import InvalidValue, RunNotFound
from service.storage.capsules import CapsuleRow

PREFIX = "/api/v1/runs/{run_id}/violations/{violation_id}/capsule"
router = APIRouter(prefix=PREFIX, tags=["capsules"], dependencies=[Read],
                   responses={**ERROR_RESPONSES, 503: {
                       "description": "rendering is not available on this server"}})
RunId = Path(min_length=1, max_length=64)
ViolationId = Path(ge=1, le=MAX_INT)
CACHED_CAPSULES = 8  # rendered capsules kept (each: steps + 1 PNGs of 320x240)


def _stored(daemon: DaemonDep, store: StoreDep, run_id: str, violation_id: int) -> CapsuleRow:
    daemon.registry.require(run_id)
    return store.capsule(run_id, violation_id)


@router.get("", response_model=CapsuleOut)
def capsule(daemon: DaemonDep, store: StoreDep, run_id: str = RunId,
            violation_id: int = ViolationId) -> CapsuleOut:
    row = _stored(daemon, store, run_id, violation_id)
    c = store.capsule_file(run_id, row)
    url = PREFIX.format(run_id=run_id, violation_id=violation_id)
    return CapsuleOut(run_id=run_id, violation_id=violation_id, env_id=c.env_id,
                      frame=c.frame, first_frame=c.first_frame, steps=c.steps, at=c.at,
                      complete=c.complete, state_spec=c.spec, state_size=c.states.shape[1],
                      action_size=c.actions.shape[1], bytes=row.file.bytes,
                      sha256=row.file.sha256, violations=[v.to_dict() for v in c.violations],
                      states_url=f"{url}/states", frame_url=url + "/frames/{k}.png",
                      clip_url=f"{url}/clip.gif")


@router.get("/states", response_class=Response, responses={200: {
    "content": {"application/octet-stream": {}},
    "description": "the capsule file, safetensors: `states` (steps + 1, state_size) and "
                   "`actions` (steps, action_size), float64"}})
def states(daemon: DaemonDep, store: StoreDep, run_id: str = RunId,
           violation_id: int = ViolationId) -> Response:
    row = _stored(daemon, store, run_id, violation_id)
    name = f"capsule-{run_id}-{violation_id}.safetensors"
    return Response(store.capsule_bytes(run_id, row), media_type="application/octet-stream",
                    headers={"Content-Disposition": f'attachment; filename="{name}"'})


@functools.lru_cache(maxsize=CACHED_CAPSULES)
def _rendered(store: StoreView, run_id: str, row: CapsuleRow,
              config_json: str) -> tuple[bytes, ...]:
    from service.capsule.render import png, render_frames  # the optional extra: on demand
    from service.config import RunConfig
    from service.envs import replay_env

    capsule = store.capsule_file(run_id, row)
    env = replay_env(RunConfig.model_validate_json(config_json))
    try:
        return tuple(png(f) for f in render_frames(capsule, env.unwrapped.model))
    finally:
        env.close()


@functools.lru_cache(maxsize=CACHED_CAPSULES)
def _clip(store: StoreView, run_id: str, row: CapsuleRow, config_json: str) -> bytes:
    import io

    import numpy as np
    from PIL import Image

    from service.capsule.render import gif

    frames = [np.asarray(Image.open(io.BytesIO(p)).convert("RGB"))
              for p in _rendered(store, run_id, row, config_json)]
    return gif(frames)


def _run_config(store: StoreDep, run_id: str) -> str:
    """The run's config JSON to render with, or RenderingUnavailable naming why not."""
    from service.capsule.render import unavailable
    from service.errors import RenderingUnavailable

    reason = unavailable()
    if reason is not None:
        raise RenderingUnavailable(reason)
    found = store.run_row(run_id)
    if found is None:
        raise RunNotFound(run_id)
    return found[1]


@router.get("/frames/{k}.png", response_class=Response, responses={200: {
    "content": {"image/png": {}}, "description": "state k of the capsule, rendered"}})
def frame_png(daemon: DaemonDep, store: StoreDep, run_id: str = RunId,
              violation_id: int = ViolationId, k: int = Path(ge=0, le=MAX_INT)) -> Response:
    row = _stored(daemon, store, run_id, violation_id)
    if k > row.steps:
        raise InvalidValue("k", k, f"must be a state of the capsule, 0..{row.steps}")
    return Response(_rendered(store, run_id, row, _run_config(store, run_id))[k],
                    media_type="image/png", headers={"Cache-Control": "max-age=3600"})


@router.get("/clip.gif", response_class=Response, responses={200: {
    "content": {"image/gif": {}},
    "description": "the capsule's states rendered as a looping animation"}})
def clip_gif(daemon: DaemonDep, store: StoreDep, run_id: str = RunId,
             violation_id: int = ViolationId) -> Response:
    row = _stored(daemon, store, run_id, violation_id)
    return Response(_clip(store, run_id, row, _run_config(store, run_id)), media_type="image/gif",
                    headers={"Cache-Control": "max-age=3600"})

"""Operations: /healthz, /readyz, Prometheus /metrics, and /api/v1 detectors and info. Routes
that read SQLite or files are plain `def` (FastAPI's thread pool); the `async` ones touch
neither."""

from __future__ import annotations

from dataclasses import asdict
from importlib.metadata import PackageNotFoundError, version

from fastapi import APIRouter, Response
from fastapi.responses import PlainTextResponse

from detectors import DETECTOR_ORDER, shipped_profiles
from service.api.deps import DaemonDep, Read, SettingsDep, StoreDep
from service.api.errors import ERROR_RESPONSES
from service.api.etag import json_response
from service.api.schemas import DetectorList, DetectorOut, Health, Info

router = APIRouter()
STATES = ("pending", "running", "paused", "stopped", "failed", "finished")


def _version() -> str:
    try:
        return version("simguard")
    except PackageNotFoundError:
        return "0+unknown"


@router.get("/healthz", response_model=Health, tags=["ops"])
async def healthz() -> Response:
    """The process answers (used by the container's HEALTHCHECK)."""
    return json_response(Health(status="ok"))


@router.get("/readyz", response_model=Health, tags=["ops"],
            responses={503: {"model": Health, "description": "not ready"}})
async def readyz(daemon: DaemonDep) -> Response:
    """The daemon is supervising its runs."""
    ok = daemon.supervising()
    return Response(Health(status="ready" if ok else "not ready").model_dump_json(),
                    status_code=200 if ok else 503, media_type="application/json")


@router.get("/metrics", response_class=PlainTextResponse, tags=["ops"], dependencies=[Read],
            responses={200: {"content": {"text/plain": {"schema": {"type": "string"}}}},
                       401: {"description": "missing or wrong bearer token", "content": {
                           "application/json": {
                               "schema": {"$ref": "#/components/schemas/ErrorBody"}}}}})
def prometheus(daemon: DaemonDep, store: StoreDep) -> PlainTextResponse:
    """Prometheus text format, per run and per detector. A run's series carry only its id, so
    they stay one series across state changes; its state is `simguard_run_state` (1 for the
    state it is in, 0 for the others)."""
    records = daemon.registry.all()
    by_state = {s: 0 for s in STATES}
    frame = ["# HELP simguard_run_frame Next frame a run collects.",
             "# TYPE simguard_run_frame gauge"]
    fps = ["# HELP simguard_run_fps Frames per second over the last status interval.",
           "# TYPE simguard_run_fps gauge"]
    state = ["# HELP simguard_run_state The run's state: 1 for the one it is in, else 0.",
             "# TYPE simguard_run_state gauge"]
    for rec in records:
        by_state[rec.state] = by_state.get(rec.state, 0) + 1
        live = daemon.live(rec.id)
        st = live or rec.status
        run = f'run="{rec.id}"'
        frame.append(f"simguard_run_frame{{{run}}} {int(st.get('frame', 0))}")
        rate = float(live.get("fps") or 0.0) if live and rec.state == "running" else 0.0
        fps.append(f"simguard_run_fps{{{run}}} {rate}")
        state += [f'simguard_run_state{{{run},state="{s}"}} {int(s == rec.state)}'
                  for s in STATES]
    lines = [*frame, *fps, *state]
    lines += ["# HELP simguard_runs Runs by state.", "# TYPE simguard_runs gauge"]
    lines += [f'simguard_runs{{state="{s}"}} {n}' for s, n in by_state.items()]
    known = {r.id for r in records}
    lines += ["# HELP simguard_violations_total Violations recorded, by run and detector.",
              "# TYPE simguard_violations_total counter"]
    for (run_id, det), n in sorted(store.violation_counts().items()):
        if run_id in known:
            lines.append(f'simguard_violations_total{{run="{run_id}",detector="{det}"}} {n}')
    lines += ["# HELP simguard_restores_total Restores made, by run.",
              "# TYPE simguard_restores_total counter"]
    for run_id, n in sorted(store.restore_counts().items()):
        if run_id in known:
            lines.append(f'simguard_restores_total{{run="{run_id}"}} {n}')
    return PlainTextResponse("\n".join(lines) + "\n",
                             media_type="text/plain; version=0.0.4; charset=utf-8")


@router.get("/api/v1/detectors", response_model=DetectorList, tags=["detectors"],
            dependencies=[Read], responses={401: ERROR_RESPONSES[401]})
def detectors() -> Response:
    """The guard's detectors (in causal order) and the shipped per-model thresholds (read from
    the package's files: a plain `def`, off the event loop)."""
    profiles = {name: asdict(p) for name, p in sorted(shipped_profiles().items())}
    return json_response(DetectorList(
        detectors=[DetectorOut(name=n, order=i) for i, n in enumerate(DETECTOR_ORDER)],
        profiles=profiles))


@router.get("/api/v1/info", response_model=Info, tags=["ops"])
def info(settings: SettingsDep) -> Response:
    """What the dashboard needs to know before it polls: is a token needed?"""
    return json_response(Info(version=_version(), auth=settings.token is not None,
                              auth_reads=settings.auth_reads,
                              max_concurrent_runs=settings.max_concurrent_runs,
                              data_dir=str(settings.data_dir)))

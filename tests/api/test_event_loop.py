"""No SQLite query runs on the event loop: while the daemon's registry is held (as a slow
query or a busy write would hold it), requests that query it wait in the thread pool and the
loop goes on answering the others."""

from __future__ import annotations

import asyncio
import threading
import time

from api_support import tiny_run
from fastapi.routing import APIRoute

from service.api import routes_ops, routes_records, routes_runs

# async routes: they query nothing themselves (the controls hand their queries to the pool)
ASYNC_ROUTES = {"healthz", "readyz", "pause_run", "resume_run", "stop_run", "restore_run",
                "dashboard"}


def test_only_routes_that_query_nothing_are_async(make_client) -> None:
    app = make_client().app
    routers = (routes_ops.router, routes_runs.router, routes_records.router, app.router)
    routes = [r for router in routers for r in router.routes if isinstance(r, APIRoute)]
    coroutines = {r.name for r in routes if asyncio.iscoroutinefunction(r.endpoint)}
    assert coroutines <= ASYNC_ROUTES, coroutines - ASYNC_ROUTES
    plain = {r.name for r in routes} - coroutines
    assert {"list_runs", "create_run", "get_run", "delete_run", "metrics", "violations",
            "checkpoints", "restores", "prometheus", "detectors", "info"} <= plain, plain


def test_a_blocked_query_does_not_block_the_event_loop(make_client) -> None:
    c = make_client()
    r = c.post("/api/v1/runs", json=tiny_run(total_frames=10_000))
    assert r.status_code == 201, r.text
    run = r.json()["id"]
    assert c.post(f"/api/v1/runs/{run}/stop").status_code == 200
    base = f"/api/v1/runs/{run}"
    waiting = [("get", "/api/v1/runs"), ("get", "/metrics"), ("get", f"{base}/metrics"),
               ("get", f"{base}/violations"), ("get", f"{base}/checkpoints"),
               ("get", f"{base}/restores"), ("post", f"{base}/pause"),
               ("post", f"{base}/resume")]
    answers: dict[str, int] = {}

    def call(method: str, url: str) -> None:
        answers[f"{method} {url}"] = c.request(method, url).status_code

    registry = c.app.state.daemon.registry
    threads = [threading.Thread(target=call, args=w) for w in waiting]
    with registry._lock:  # every registry query now waits for it
        for t in threads:
            t.start()
        time.sleep(1.0)
        probe = threading.Thread(target=call, args=("get", "/healthz"))
        probe.start()
        probe.join(5.0)
        blocked = [t.is_alive() for t in threads]
        served = answers.get("get /healthz")
    for t in threads:
        t.join(30.0)
    assert served == 200, "the event loop was blocked by a waiting query"
    assert all(blocked), blocked  # they were waiting on the registry while it answered
    assert answers == {"get /healthz": 200, "get /api/v1/runs": 200, "get /metrics": 200,
                       f"get {base}/metrics": 200, f"get {base}/violations": 200,
                       f"get {base}/checkpoints": 200, f"get {base}/restores": 200,
                       f"post {base}/pause": 409, f"post {base}/resume": 200}, answers

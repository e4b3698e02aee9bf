"""GET /api/v1/runs/{id}/violations/{vid}/capsule: a real daemon trains a guarded ThinWall-v0
run; a wall crossing's capsule is served (metadata, the file as a download, a rendered PNG
where the server can render, 503 naming why where it cannot); 404 and 422 name the field."""

from __future__ import annotations

import hashlib
import io
import signal
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
import safetensors.numpy
from api_support import free_port, start_daemon, wait_for
from fastapi.testclient import TestClient

from service.capsule import render

RUN = dict(env_id="simguard/ThinWall-v0", seed=0, hidden_sizes=[16], batch_size=16,
           replay_capacity=1000, block_size=100, learning_starts=10**6,
           epsilon_decay_frames=500, on_violation="alert", total_frames=600)


def _crossing(get: Callable[[str], Any], run_id: str) -> int:
    """A tunnelling violation of the finished run that has a capsule."""
    found = get(f"/api/v1/runs/{run_id}/violations?detector=tunnelling").json()["violations"]
    assert found, "600 random frames on ThinWall-v0 crossed no wall"
    return int(found[0]["id"])


def _finished_run(get: Callable[[str], Any], post: Callable[..., Any]) -> str:
    created = post("/api/v1/runs", json=RUN)
    assert created.status_code == 201, created.text
    run_id: str = created.json()["id"]
    wait_for(lambda: get(f"/api/v1/runs/{run_id}").json()["state"] == "finished", timeout=120)
    return run_id


def test_capsule_metadata_download_and_errors(make_client: Callable[..., TestClient],
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    c = make_client(max_concurrent_runs=1)
    run_id = _finished_run(c.get, c.post)
    vid = _crossing(c.get, run_id)
    url = f"/api/v1/runs/{run_id}/violations/{vid}/capsule"
    meta = c.get(url)
    assert meta.status_code == 200, meta.text
    m = meta.json()
    assert (m["run_id"], m["violation_id"], m["env_id"]) == (run_id, vid, RUN["env_id"])
    assert m["first_frame"] == m["frame"] - m["at"] and m["steps"] > m["at"] >= 0
    assert any(v["detector"] == "tunnelling" for v in m["violations"])
    file = c.get(m["states_url"])
    assert file.status_code == 200 and file.headers["content-type"] == "application/octet-stream"
    assert "attachment" in file.headers["content-disposition"]
    assert len(file.content) == m["bytes"]
    assert hashlib.sha256(file.content).hexdigest() == m["sha256"]
    arrays = safetensors.numpy.load(file.content)
    assert arrays["states"].shape == (m["steps"] + 1, m["state_size"])
    assert arrays["actions"].shape == (m["steps"], m["action_size"])
    x = arrays["states"][:, 1]  # QPOS[0] follows TIME: the ball crossed the wall's plane
    assert x[m["at"]] < 0.5 < x[m["at"] + 1]

    missing = c.get(f"/api/v1/runs/{run_id}/violations/999999/capsule")
    assert missing.status_code == 404
    assert (missing.json()["field"], missing.json()["value"]) == ("violation_id", 999999)
    beyond = c.get(f"{url}/frames/{m['steps'] + 1}.png")
    assert beyond.status_code == 422 and beyond.json()["field"] == "k"

    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.delenv("DISPLAY", raising=False)
    render.unavailable.cache_clear()
    try:
        refused = c.get(f"{url}/frames/0.png")
    finally:
        render.unavailable.cache_clear()
    assert refused.status_code == 503
    assert "MUJOCO_GL is not set" in refused.json()["message"]
    assert refused.json()["error"] == "RenderingUnavailable"


def test_a_rendered_frame_is_a_png_over_http(tmp_path: Path) -> None:
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    proc = start_daemon(tmp_path / "data", port, env={"MUJOCO_GL": "egl"})
    try:
        def get(path: str) -> httpx.Response:
            return httpx.get(base + path, timeout=60)

        def post(path: str, **kw: Any) -> httpx.Response:
            return httpx.post(base + path, timeout=60, **kw)

        run_id = _finished_run(get, post)
        vid = _crossing(get, run_id)
        m = get(f"/api/v1/runs/{run_id}/violations/{vid}/capsule").json()
        r = get(m["frame_url"].format(k=m["at"] + 1))
        if r.status_code == 503:
            pytest.skip(f"this machine cannot render: {r.json()['message']}")
        assert r.status_code == 200 and r.headers["content-type"] == "image/png"
        from PIL import Image

        image = np.asarray(Image.open(io.BytesIO(r.content)).convert("RGB"))
        assert image.shape == (240, 320, 3)
        assert (image[:2] == (255, 0, 0)).all()  # the violating step's frame is framed red
        clip = get(m["clip_url"])
        assert clip.status_code == 200 and clip.headers["content-type"] == "image/gif"
        animation = Image.open(io.BytesIO(clip.content))
        assert animation.size == (320, 240) and animation.n_frames > 1
        shown = 0  # ms; pillow merges a frame identical to the one before into its time
        for k in range(animation.n_frames):
            animation.seek(k)
            shown += animation.info["duration"]
        assert shown == (m["steps"] + 1) * 100  # every state, 10 a second
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)

"""The dashboard shows a violation's capsule (real headless Chromium, a real daemon with
MUJOCO_GL=egl): clicking a ThinWall-v0 wall crossing loads its rendered frame (naturalWidth
> 0), the evidence beside it, and the arrow keys step to the states before and after."""

from __future__ import annotations

import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.api.api_support import free_port, start_daemon, wait_for
from tests.e2e.test_dashboard import _browser

pytestmark = pytest.mark.slow

RUN = dict(env_id="simguard/ThinWall-v0", seed=0, hidden_sizes=[16], batch_size=16,
           replay_capacity=1000, block_size=100, learning_starts=10**6,
           epsilon_decay_frames=500, on_violation="alert", total_frames=600)


@pytest.fixture
def browser_page(tmp_path: Path) -> Iterator[tuple[Any, list[str]]]:
    yield from _browser(tmp_path)


def _note(page: Any) -> str:
    return str(page.text_content("#capsule-note") or "")


def test_clicking_a_violation_shows_its_capsule(tmp_path: Path,
                                                browser_page: tuple[Any, list[str]]) -> None:
    page, problems = browser_page
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    proc = start_daemon(tmp_path / "data", port, env={"MUJOCO_GL": "egl"})
    try:
        run_id = httpx.post(f"{base}/api/v1/runs", json=RUN, timeout=30).json()["id"]
        wait_for(lambda: httpx.get(f"{base}/api/v1/runs/{run_id}", timeout=5)
                 .json()["state"] == "finished", timeout=120)
        crossing = httpx.get(f"{base}/api/v1/runs/{run_id}/violations?detector=tunnelling",
                             timeout=5).json()["violations"][0]
        meta = httpx.get(f"{base}/api/v1/runs/{run_id}/violations/{crossing['id']}/capsule",
                         timeout=10).json()
        page.goto(base + "/")
        page.click(f'#runs tr[data-id="{run_id}"]')
        row = f'#violations tr[data-vid="{crossing["id"]}"]'
        page.wait_for_selector(row, timeout=30_000)
        page.click(row)
        page.wait_for_function("document.getElementById('capsule-frame').naturalWidth > 0",
                               timeout=60_000)
        assert page.evaluate("document.getElementById('capsule-frame').naturalWidth") == 320
        assert '"detector": "tunnelling"' in (page.text_content("#evidence") or "")
        violating = meta["at"] + 1
        assert _note(page).startswith(f"state {violating} of {meta['steps']}: after the "
                                      f"violating step (frame {meta['frame']:,})")
        page.keyboard.press("ArrowLeft")
        page.wait_for_function(
            f"document.getElementById('capsule-note').textContent.startsWith("
            f"'state {violating - 1} of')", timeout=30_000)
        assert problems == []
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(60)

"""The dashboard in real headless Chromium against a real daemon on loopback: the page loads
with no console errors, a live run's return curve grows while polling, and a restore made from
the page (frame picked on the chart) shows up in the run's restores."""

from __future__ import annotations

import signal
import tempfile
from pathlib import Path

import httpx
import pytest

from tests.api.api_support import free_port, start_daemon, tiny_run, wait_for

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@pytest.mark.slow
def test_dashboard_in_chromium(tmp_path: Path) -> None:
    playwright = pytest.importorskip("playwright.sync_api")
    if not CHROMIUM.exists():
        pytest.fail("Debian's chromium is needed: apt-get install -y chromium chromium-driver")
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    proc = start_daemon(tmp_path / "data", port)
    try:
        run_id = httpx.post(f"{base}/api/v1/runs", json=tiny_run(seed=11),
                            timeout=30).json()["id"]
        wait_for(lambda: httpx.get(f"{base}/api/v1/runs/{run_id}", timeout=5)
                 .json()["frame"] > 300, timeout=90)
        problems: list[str] = []
        with playwright.sync_playwright() as pw:
            browser = pw.chromium.launch_persistent_context(
                tempfile.mkdtemp(dir=tmp_path), executable_path=str(CHROMIUM), args=ARGS,
                headless=True)
            page = browser.new_page()
            page.on("console", lambda m: problems.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: problems.append(str(e)))
            page.goto(base + "/")
            page.wait_for_selector(f'#runs tr[data-id="{run_id}"]', timeout=30_000)
            chart = page.locator("#chart-return")

            def points() -> int:
                return int(chart.get_attribute("data-points") or 0)

            first = wait_for(points, timeout=30)
            wait_for(lambda: points() > first, timeout=60)  # the curve grows while polling

            box = chart.bounding_box()
            assert box is not None
            chart.click(position={"x": box["width"] * 0.5, "y": box["height"] / 2})
            picked = int(page.input_value("#restore-frame"))
            assert picked > 0
            page.click("#btn-restore")
            page.wait_for_function(
                "document.getElementById('action-msg').textContent.startsWith('restored')",
                timeout=30_000)
            restores = httpx.get(f"{base}/api/v1/runs/{run_id}/restores",
                                 timeout=5).json()["restores"]
            manual = [r for r in restores if r["reason"] == "manual"]
            assert [r["target_frame"] for r in manual] == [picked]
            page.wait_for_selector(f'#restores tr[data-rid="{manual[0]["id"]}"]',
                                   timeout=10_000)
            browser.close()
        assert problems == []
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(60)

"""The dashboard in real headless Chromium against a real daemon on loopback.

1. A live run: the page loads with no console errors, the return curve grows while polling,
   and a restore made from the page (frame picked on the chart) shows up in the run's restores.
2. A run with over a thousand restores and violations, all made by the real guard and restore
   engine in the daemon's worker (a guard profile tight enough that about one step in eight is
   a false alarm that rolls back): the curves stay visible (pixels of
   their colour in the charts, none of the restores' red), the restores are binned on their
   own lane, zoom and pan apply to every chart, hover shows values, the lane labels are whole,
   numbers have significant digits, badges fit, each restore's kind is named. The page is
   saved to artifacts/dashboard.png (CI keeps it; docs/dashboard.png is a copy of one).
"""

from __future__ import annotations

import signal
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.api.api_support import ROOT, free_port, start_daemon, tiny_run, wait_for

pytestmark = pytest.mark.slow  # the fast suite leaves these out (addopts: -m 'not slow')

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
SCREENSHOT = ROOT / "artifacts" / "dashboard.png"
LINE_COLOURS = {"chart-return": (42, 110, 245), "chart-loss": (232, 89, 12),
                "chart-fps": (43, 138, 62)}
RESTORE_RED = (201, 42, 42)
CHARTS = ["chart-return", "chart-loss", "chart-fps", "chart-lanes"]


def _browser(tmp_path: Path) -> Iterator[tuple[Any, list[str]]]:
    """A page in Debian's Chromium (never a downloaded browser) and the errors it logs."""
    playwright = pytest.importorskip("playwright.sync_api")
    if not CHROMIUM.exists():
        pytest.fail("Debian's chromium is needed: apt-get install -y chromium chromium-driver")
    problems: list[str] = []
    with playwright.sync_playwright() as pw:
        browser = pw.chromium.launch_persistent_context(
            tempfile.mkdtemp(dir=tmp_path), executable_path=str(CHROMIUM), args=ARGS,
            headless=True, viewport={"width": 1440, "height": 1500})
        page = browser.new_page()
        page.on("console", lambda m: problems.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: problems.append(str(e)))
        yield page, problems
        browser.close()


@pytest.fixture
def browser_page(tmp_path: Path) -> Iterator[tuple[Any, list[str]]]:
    yield from _browser(tmp_path)


def test_dashboard_live_run(tmp_path: Path, browser_page: tuple[Any, list[str]]) -> None:
    page, problems = browser_page
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    proc = start_daemon(tmp_path / "data", port)
    try:
        run_id = httpx.post(f"{base}/api/v1/runs", json=tiny_run(seed=11),
                            timeout=30).json()["id"]
        wait_for(lambda: httpx.get(f"{base}/api/v1/runs/{run_id}", timeout=5)
                 .json()["frame"] > 300, timeout=90)
        page.goto(base + "/")
        page.wait_for_selector(f'#runs tr[data-id="{run_id}"]', timeout=30_000)
        chart = page.locator("#chart-return")

        def points() -> int:
            return int(chart.get_attribute("data-points") or 0)

        first = wait_for(points, timeout=30)
        wait_for(lambda: points() > first, timeout=60)  # the curve grows while polling

        over = page.locator("#chart-return .u-over")
        box = over.bounding_box()
        assert box is not None
        over.click(position={"x": box["width"] * 0.5, "y": box["height"] / 2})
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
        page.wait_for_selector(f'#restores tr[data-rid="{manual[0]["id"]}"]', timeout=10_000)
        assert problems == []
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(60)


def dense_run() -> dict[str, Any]:
    """InvertedPendulum-v5 whose instability detector takes a twenty-fifth of each dof's
    velocity limit for impossible: about one step in eight is a false alarm, which rolls back
    (and ends its episode); the others finish theirs. 9,000 frames make over 1,000 restores."""
    return tiny_run(seed=5, on_violation="rollback", guard_profile={"velocity_scale": 0.04},
                    epsilon_decay_frames=20_000, total_frames=9000)


def _colour_pixels(page: Any, chart: str, rgb: tuple[int, int, int]) -> int:
    """Pixels within 40 of `rgb` per channel in the chart's canvas (the plot and its axes)."""
    return int(page.evaluate("""([sel, [r, g, b]]) => {
        const c = document.querySelector(sel);
        const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
        let n = 0;
        for (let i = 0; i < d.length; i += 4) {
            if (d[i + 3] > 128 && Math.abs(d[i] - r) < 40 && Math.abs(d[i + 1] - g) < 40
                && Math.abs(d[i + 2] - b) < 40) n++;
        }
        return n;
    }""", [f"#{chart} canvas", list(rgb)]))


def _ranges(page: Any) -> list[list[float]]:
    return page.evaluate("Charts.charts().map((u) => [u.scales.x.min, u.scales.x.max])")


def _canvas(page: Any, chart: str) -> str:
    return str(page.evaluate(f"document.querySelector('#{chart} canvas').toDataURL()"))


def _drag(page: Any, chart: str, x0: float, x1: float, shift: bool = False) -> None:
    box = page.locator(f"#{chart} .u-over").bounding_box()
    y = box["y"] + box["height"] / 2
    if shift:
        page.keyboard.down("Shift")
    page.mouse.move(box["x"] + box["width"] * x0, y)
    page.mouse.down()
    page.mouse.move(box["x"] + box["width"] * x1, y, steps=8)
    page.mouse.up()
    if shift:
        page.keyboard.up("Shift")


def test_dashboard_with_thousands_of_restores(tmp_path: Path,
                                              browser_page: tuple[Any, list[str]]) -> None:
    page, problems = browser_page
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    api = f"{base}/api/v1"
    proc = start_daemon(tmp_path / "data", port, env={"SIMGUARD_STATUS_INTERVAL_S": "0.1"})
    try:
        run_id = httpx.post(f"{api}/runs", json=dense_run(), timeout=60).json()["id"]
        wait_for(lambda: httpx.get(f"{api}/runs/{run_id}", timeout=5)
                 .json()["state"] == "finished", timeout=240, every=1.0)
        # two restores of the other kinds, through the API: exact to a checkpoint, paper
        frame = httpx.get(f"{api}/runs/{run_id}", timeout=5).json()["frame"]
        exact = httpx.post(f"{api}/runs/{run_id}/restore", timeout=60,
                           json={"frame": frame - 150, "mode": "exact"}).json()
        paper = httpx.post(f"{api}/runs/{run_id}/restore", timeout=60,
                           json={"frame": exact["frame_after"] - 20, "mode": "paper"}).json()
        assert exact["checkpoint_frame"] is not None and paper["case"] in (1, 2, 3)
        run = httpx.get(f"{api}/runs/{run_id}", timeout=5).json()
        restores = httpx.get(f"{api}/runs/{run_id}/restores", timeout=5).json()["restores"]
        assert len(restores) >= 1000 and run["restores"] == len(restores)
        detectors = [d["name"] for d in
                     httpx.get(f"{api}/detectors", timeout=5).json()["detectors"]]

        page.goto(base + "/")
        page.wait_for_function(
            f"+document.getElementById('chart-lanes').dataset.restores === {len(restores)}",
            timeout=60_000)
        page.wait_for_timeout(300)  # the draw that follows the data

        # the curves are drawn, and no restore marker covers them
        for chart, rgb in LINE_COLOURS.items():
            assert _colour_pixels(page, chart, rgb) > 400, chart
            assert _colour_pixels(page, chart, RESTORE_RED) == 0, chart
        assert _colour_pixels(page, "chart-lanes", RESTORE_RED) > 200  # the restores' lane

        # labels: every lane named in full, inside its box, left of the plot
        labels = page.eval_on_selector_all("#chart-lanes .lane-label", """els => els.map(e => {
            const r = e.getBoundingClientRect();
            return [e.textContent, e.scrollWidth, e.clientWidth, r.right];
        })""")
        assert [t for t, *_ in labels] == [*detectors, "restores", "checkpoints",
                                           "replay window"]
        assert {"instability", "kinematics", "penetration", "tunnelling", "energy"} <= \
            set(detectors)
        plots = [page.locator(f"#{c} .u-over").bounding_box() for c in CHARTS]
        for text, scroll_w, client_w, right in labels:
            assert 0 < scroll_w <= client_w, text
            assert right <= plots[3]["x"], text
        assert len({round(p["x"]) for p in plots}) == 1  # the plots line up
        loss_caption = page.locator("#chart-loss").locator("xpath=..").locator("figcaption")
        caption = loss_caption.bounding_box()
        assert caption["y"] + caption["height"] <= plots[1]["y"]

        # numbers: significant digits, never "0.0000"
        stats = dict(zip(page.locator("#stats dt").all_inner_texts(),
                         page.locator("#stats dd").all_inner_texts(), strict=True))
        assert stats["loss"] != "0.0000"
        assert float(stats["loss"]) == pytest.approx(run["loss"], rel=1e-3)

        # badges inside the Runs panel
        panel = page.locator("#list").bounding_box()
        for badge in page.locator("#runs .state").all():
            b = badge.bounding_box()
            assert b["x"] >= panel["x"] and b["x"] + b["width"] <= panel["x"] + panel["width"]

        # the restores' kinds, newest first: no "null"
        rows = page.locator("#restores tbody tr").all_inner_texts()
        assert "paper, case" in rows[0] and "exact, checkpoint" in rows[1]
        assert "instability #" in rows[2]
        assert "exact, live state" in rows[2]
        assert not any("null" in r or "undefined" in r for r in rows)
        for table in ("#violations", "#restores"):  # no column runs out of its panel
            assert page.eval_on_selector(table, "t => t.scrollWidth <= t.parentElement.clientWidth")

        # zoom: a drag on one chart sets the same, narrower range on all and they redraw
        whole = _ranges(page)
        assert all(r == whole[0] for r in whole)
        assert whole[0][0] == 0 and whole[0][1] >= run["frame"]
        before = {c: _canvas(page, c) for c in CHARTS}
        _drag(page, "chart-return", 0.3, 0.6)
        zoomed = _ranges(page)
        assert all(r == zoomed[0] for r in zoomed)
        span, whole_span = zoomed[0][1] - zoomed[0][0], whole[0][1] - whole[0][0]
        assert 0.2 * whole_span < span < 0.4 * whole_span
        assert zoomed[0][0] > whole[0][0]
        page.wait_for_timeout(100)
        assert all(_canvas(page, c) != before[c] for c in CHARTS)

        # pan: shift-drag on another chart moves the range, same width
        _drag(page, "chart-lanes", 0.6, 0.4, shift=True)
        panned = _ranges(page)
        assert all(r == panned[0] for r in panned)
        assert panned[0][0] > zoomed[0][0]
        assert panned[0][1] - panned[0][0] == pytest.approx(span, abs=2)

        # double-click: the whole run again
        page.locator("#chart-fps .u-over").dblclick()
        assert _ranges(page) == whole

        # hover: the legend shows the value under the cursor, the lanes what lies there,
        # and the cursor stands at the same frame on every chart
        box = plots[0]
        page.mouse.move(box["x"] + box["width"] * 0.55, box["y"] + box["height"] / 2)
        page.wait_for_timeout(100)
        legend = page.locator("#chart-return .u-legend .u-series").nth(1)
        assert legend.locator(".u-value").inner_text() not in ("", "–", "0.0000")
        hover = page.inner_text("#lane-hover")
        assert hover.startswith("frames ") and ("restores" in hover or "no events" in hover)
        lefts = page.evaluate("Charts.charts().map((u) => u.cursor.left)")
        assert max(lefts) - min(lefts) <= 1 and lefts[0] > 0

        SCREENSHOT.parent.mkdir(exist_ok=True)
        page.screenshot(path=str(SCREENSHOT), full_page=False)
        assert problems == []
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(60)

"""The dashboard's Audit button and restore points in headless Chromium against a real daemon
on loopback: a ThinWall-v0 run trained with the guard off is audited from the page, the result
and progress appear, and each checkpoint is marked against the crossings the audit found."""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.api.api_support import free_port, start_daemon, wait_for
from tests.e2e.test_dashboard import browser_page  # noqa: F401  (the fixture)

pytestmark = pytest.mark.slow

RUN = dict(env_id="simguard/ThinWall-v0", guard=False, seed=5, hidden_sizes=[16],
           batch_size=16, replay_capacity=2000, block_size=250, learning_starts=200,
           train_every=4, epsilon_decay_frames=1000, total_frames=1500)


def test_audit_button_and_restore_points(tmp_path: Path,
                                         browser_page: tuple[Any, list[str]]) -> None:  # noqa: F811
    page, problems = browser_page
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    proc = start_daemon(tmp_path / "data", port)
    try:
        run_id = httpx.post(f"{base}/api/v1/runs", json=RUN, timeout=30).json()["id"]
        wait_for(lambda: httpx.get(f"{base}/api/v1/runs/{run_id}", timeout=5)
                 .json()["state"] == "finished", timeout=120)
        page.goto(base + "/")
        page.wait_for_selector(f'#runs tr[data-id="{run_id}"]', timeout=30_000)
        page.wait_for_selector("#checkpoints tr[data-frame]", timeout=30_000)
        assert page.is_enabled("#btn-audit")
        page.click("#btn-audit")
        page.wait_for_function(
            "document.getElementById('audit-result').textContent.includes('re-simulated')",
            timeout=120_000)
        text = page.text_content("#audit-result") or ""
        assert "bit-identical" in text and "1,500 of 1,500" in text
        first = int(page.evaluate("state.audit.result.first_new_frame"))
        rows = page.eval_on_selector_all(
            "#checkpoints tr[data-frame]",
            "rs => rs.map(r => [Number(r.dataset.frame), r.className, r.cells[2].textContent])")
        assert rows and any(f <= first for f, _, _ in rows)
        for frame, cls, rel in rows:
            if frame <= first:
                assert cls == "clean" and rel.startswith("before every violation"), rel
            else:
                assert cls == "" and rel.startswith("after "), rel
        page.click(f'#checkpoints tr[data-frame="{rows[-1][0]}"]')
        assert int(page.input_value("#restore-frame")) == rows[-1][0]
        assert page.input_value("#restore-mode") == "exact"
        assert problems == []
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(60)

"""SIGINT (Ctrl-C) and SIGTERM take the same clean path: every run checkpoints where it
stopped, one log line says so, the daemon exits 0 with no traceback. The log lines (text, or
JSON with --log-format json or a settings file) carry the run they concern."""

from __future__ import annotations

import json
import re
import signal
import sqlite3
from pathlib import Path

import httpx
import pytest
from api_support import free_port, start_daemon, tiny_run, wait_for

TEXT_LINE = re.compile(r"^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3} [A-Z]+ \S+ run=(\S+): (.*)$")


def _log(out: str, fmt: str) -> list[dict[str, str]]:
    """The daemon's and its workers' log lines as {run, message, event?}; the one line
    printed for the operator (the dashboard's address) is not a log line."""
    lines = [x for x in out.splitlines() if x and not x.startswith("simguard: dashboard at")]
    if fmt == "json":
        return [json.loads(x) for x in lines]
    parsed = []
    for x in lines:
        m = TEXT_LINE.match(x)
        assert m, f"not a log line: {x!r}"
        parsed.append({"run": m[1], "message": m[2]})
    return parsed


def _newest_checkpoint(data: Path, run_id: str) -> tuple[int, str]:
    with sqlite3.connect(f"file:{data / 'simguard.db'}?mode=ro", uri=True) as db:
        return db.execute("SELECT frame, reason FROM checkpoints WHERE run_id=? ORDER BY frame "
                          "DESC", (run_id,)).fetchone()


@pytest.mark.parametrize("sig, fmt", [(signal.SIGINT, "json"), (signal.SIGTERM, "text")])
def test_a_signal_stops_cleanly_and_logs_each_checkpoint(tmp_path: Path, sig: int,
                                                         fmt: str) -> None:
    data, port = tmp_path / "data", free_port()
    headers: dict[str, str] = {}
    if fmt == "json":  # by flag
        extra = ["--log-format", "json"]
    else:  # by settings file: text lines, and a token the API then asks for
        config = tmp_path / "daemon.yaml"
        config.write_text("status_interval_s: 0.2\napi_token: s3cret\n")
        extra, headers = ["--config", str(config)], {"Authorization": "Bearer s3cret"}
    proc = start_daemon(data, port, *extra)
    try:
        c = httpx.Client(base_url=f"http://127.0.0.1:{port}/api/v1", timeout=30,
                         headers=headers)
        if headers:
            assert httpx.post(f"http://127.0.0.1:{port}/api/v1/runs",
                              json=tiny_run()).status_code == 401
        run_id = c.post("/runs", json=tiny_run()).json()["id"]
        wait_for(lambda: c.get(f"/runs/{run_id}").json()["frame"] > 150, timeout=90)
        if sig == signal.SIGTERM:  # a paused run checkpoints the same way
            assert c.post(f"/runs/{run_id}/pause").json()["state"] == "paused"
    finally:
        proc.send_signal(sig)
        raw, _ = proc.communicate(timeout=60)
    out = raw.decode()
    assert proc.returncode == 0, out[-3000:]
    assert "Traceback" not in out and "KeyboardInterrupt" not in out, out[-3000:]

    lines = _log(out, fmt)
    mine = [x for x in lines if x["run"] == run_id]
    stops = [x for x in mine if "checkpointed at frame" in x["message"]]
    assert len(stops) == 1, mine
    frame = int(re.search(r"checkpointed at frame (\d+)", stops[0]["message"])[1])
    # the worker checkpointed where it stopped (a block boundary needs no second one)
    assert _newest_checkpoint(data, run_id) == (frame, "block" if frame % 100 == 0 else "close")
    assert any(x["message"].startswith("started at frame 0") for x in mine), mine
    if fmt == "json":
        assert stops[0]["event"] == "checkpoint" and stops[0]["frame"] == frame
    assert {x["run"] for x in lines} == {"-", run_id}

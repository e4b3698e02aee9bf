"""Logging: text or JSON lines with the run on each, configured by whoever starts a process and
never at import; a worker summarizes violations and restores per interval instead of writing a
line per violation."""

from __future__ import annotations

import json
import logging
import re
import subprocess
import sys
from pathlib import Path

import pytest

from service.daemon.summary import ViolationSummary
from service.presets import preset_config
from service.run import Run

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = """
import logging, sys
from service.logs import configure_logging
configure_logging("info", sys.argv[1], run_id=sys.argv[2] or None)
log = logging.getLogger("simguard.test")
log.info("plain")
log.warning("about %s", "another", extra={"run": "r2", "event": "restore", "frame": 7})
log.debug("hidden")
try:
    1 / 0
except ZeroDivisionError:
    log.exception("failed")
"""


def _lines(fmt: str, run_id: str) -> list[str]:
    done = subprocess.run([sys.executable, "-c", SCRIPT, fmt, run_id], cwd=ROOT,
                          capture_output=True, text=True, timeout=30, check=True)
    return done.stderr.splitlines()


def test_json_lines_carry_the_run_and_the_facts() -> None:
    rows = [json.loads(x) for x in _lines("json", "r1")]
    assert [(r["run"], r["message"], r["level"]) for r in rows] == [
        ("r1", "plain", "info"), ("r2", "about another", "warning"), ("r1", "failed", "error")]
    assert rows[1]["event"] == "restore" and rows[1]["frame"] == 7
    assert "ZeroDivisionError" in rows[2]["exc"]
    assert all(r["logger"] == "simguard.test" and isinstance(r["pid"], int) for r in rows)


def test_text_lines_carry_the_run() -> None:
    lines = [x for x in _lines("text", "") if re.match(r"^\d{4}-", x)]
    assert [re.search(r" run=(\S+): (.*)$", x).groups() for x in lines] == [
        ("-", "plain"), ("r2", "about another"), ("-", "failed")]


def test_nothing_configures_logging_at_import() -> None:
    code = ("import logging, service.serve_cli, service.daemon.core, service.daemon.worker; "
            "assert not logging.getLogger().handlers, logging.getLogger().handlers")
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True, timeout=60)


def test_violations_are_summarized_per_interval(tmp_path: Path,
                                               caplog: pytest.LogCaptureFixture) -> None:
    config = preset_config("simguard/ThinWall-v0", frames=5000, hidden_sizes=(16,),
                           learning_starts=10_000)
    with Run.create(config, tmp_path) as run:
        summary = ViolationSummary(run, interval_s=3600.0)
        caplog.set_level(logging.INFO, "simguard.worker")
        while run.session_violations < 3 and run.frame < 20_000:
            frame = run.frame
            run.step(1)
            if run.session_violations:
                summary.note_frame(frame)
            summary.maybe_log()  # inside the interval: nothing yet
        assert run.session_violations >= 3
        assert not caplog.records
        run.restore(run.frame - 1)
        summary.manual_restore()
        summary.maybe_log(force=True)
        (line,) = caplog.records
        facts = vars(line)
        assert facts["event"] == "violations"
        assert facts["violations"] == run.session_violations
        assert facts["by_detector"] == dict(run.session_by_detector)
        assert facts["restores"] == run.session_restores - 1  # the manual one is not counted
        assert f"{run.session_violations} violations" in line.getMessage()
        summary.maybe_log(force=True)  # nothing new: no line
        assert len(caplog.records) == 1

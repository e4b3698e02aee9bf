"""Logging of the daemon and its workers: one stderr handler on the root logger, text or JSON
lines, each with the run it concerns (`run=-` when none). Configured once by whoever starts a
process (`simguard serve`, a worker), never at import.

Callers pass what a line is about as `extra`: `run` (the run id), `event` (start, resume,
pause, continue, restore, violations, checkpoint, finish, failure, ...) and any facts (frame,
counts); JSON lines carry them as fields."""

from __future__ import annotations

import json
import logging
import sys
import time
from typing import Any, Literal

LogFormat = Literal["text", "json"]
TEXT_FORMAT = "%(asctime)s %(levelname)s %(name)s run=%(run)s: %(message)s"
# attributes every LogRecord has; the rest of a record's __dict__ came in through `extra`
# (uvicorn's color_message is its message with terminal colours: noise in JSON)
_STANDARD = set(vars(logging.LogRecord("", 0, "", 0, "", None, None))) | {
    "message", "asctime", "color_message"}


class RunField(logging.Filter):
    """Gives every record a `run`: the caller's, else the process's own (a worker's run)."""

    def __init__(self, run_id: str | None) -> None:
        super().__init__()
        self.run_id = run_id or "-"

    def filter(self, record: logging.LogRecord) -> bool:
        if getattr(record, "run", None) is None:
            record.run = self.run_id
        return True


class JsonFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        out: dict[str, Any] = {
            "time": time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(record.created))
                    + f".{int(record.msecs):03d}Z",
            "level": record.levelname.lower(), "logger": record.name, "pid": record.process,
            "run": getattr(record, "run", "-"), "message": record.getMessage()}
        for key, value in vars(record).items():
            if key not in _STANDARD and key not in out:
                out[key] = value
        if record.exc_info:
            out["exc"] = self.formatException(record.exc_info)
        return json.dumps(out, default=str)


def configure_logging(level: str, fmt: LogFormat, run_id: str | None = None) -> None:
    """Replace the root logger's handlers with one stderr handler in `fmt`."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(JsonFormatter() if fmt == "json" else logging.Formatter(TEXT_FORMAT))
    handler.addFilter(RunField(run_id))
    root = logging.getLogger()
    for old in list(root.handlers):
        root.removeHandler(old)
    root.addHandler(handler)
    root.setLevel(level.upper())
    # uvicorn's loggers keep no handlers of their own (log_config=None): theirs come here too
    for name in ("uvicorn", "uvicorn.error"):
        logging.getLogger(name).handlers.clear()
        logging.getLogger(name).propagate = True

"""A worker's summary lines about violations and restores: one line per interval in which any
happened (counts by detector, the frames they span, the automatic restores), never one line
per violation, which a glitchy env would turn into thousands a second."""

from __future__ import annotations

import logging
import time
from collections import Counter
from typing import Any

log = logging.getLogger("simguard.worker")


class ViolationSummary:
    def __init__(self, run: Any, interval_s: float) -> None:
        self.run, self.interval_s = run, interval_s
        self._seen: Counter[str] = Counter(run.session_by_detector)
        self._restores = run.session_restores
        self._manual = 0  # restores by command: logged on their own, not counted here
        self._first_frame: int | None = None
        self._last = time.monotonic()

    def manual_restore(self) -> None:
        self._manual += 1

    def note_frame(self, frame: int) -> None:
        """Called per step that brought violations or restores: the span the line covers."""
        if self._first_frame is None:
            self._first_frame = frame

    def maybe_log(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last < self.interval_s:
            return
        now_counts = Counter(self.run.session_by_detector)
        new = now_counts - self._seen
        restores = self.run.session_restores - self._restores - self._manual
        span_s = now - self._last
        self._seen, self._restores, self._manual = now_counts, self.run.session_restores, 0
        self._last = now
        first, self._first_frame = self._first_frame, None
        if not new and not restores:
            return
        total = sum(new.values())
        detail = ", ".join(f"{d} {n}" for d, n in sorted(new.items(), key=lambda x: -x[1]))
        frames = f"frames {first}-{self.run.frame}" if first is not None else \
            f"to frame {self.run.frame}"
        log.warning("%d violations in %.0f s (%s): %s; %d automatic restores", total, span_s,
                    frames, detail or "none", restores,
                    extra={"event": "violations", "violations": total,
                           "by_detector": dict(new), "restores": restores,
                           "frame": self.run.frame, "first_frame": first,
                           "seconds": round(span_s, 3)})

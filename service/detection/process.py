"""Deferred detection: the detectors run in their own process, behind the step loop.

The run's guard records each step (detectors.GuardConfig(inline=False)); `DeferredDetector`
hands the records over in batches of `lag` frames to a child process (service/detection/
child.py) that builds the same env and guard from the run's config and checks them in order
with a `RecordChecker`. Findings come
back tagged with their frame and the run's restore epoch (records of a history a restore
threw away are never acted on). Memory is bounded: with more than two batches outstanding the
step loop waits for the child (back-pressure). A child that dies is a `DetectorFailed` error
naming its exit code and the frames it had not cleared, never a silent loss of checking.
"""

from __future__ import annotations

import contextlib
import socket
import subprocess
import sys
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

from detectors import GuardRecord, Violation
from service.config import RunConfig
from service.detection import records
from service.errors import SimguardError

# How long `drain` and back-pressure wait for one reply before checking the child is alive.
_POLL_S = 0.5


class DetectorFailed(SimguardError):
    """The detector process died or answered with an error: the run cannot be checked."""

    http_status = 500


@dataclass(frozen=True)
class LateFinding:
    """Violations of the record tagged `frame` (made in restore epoch `epoch`)."""

    epoch: int
    frame: int
    violations: tuple[Violation, ...]


class DeferredDetector:
    """The run's side of deferred detection. `submit` each record in order (resets too),
    `poll` for findings; `unchecked` are the records handed over or buffered and not yet
    cleared (a checkpoint stores them)."""

    def __init__(self, config: RunConfig, lag: int, obs_size: int, action_size: int,
                 discrete: bool) -> None:
        self.lag = lag
        # batches travel as plain arrays (records.pack): a tenth of pickling each record
        self._sizes = (obs_size, action_size)
        # A fresh interpreter (`python -m service.detection.child`), not multiprocessing's
        # spawn: that would re-import the caller's main module, and a user's script with no
        # `if __name__ == "__main__"` guard would start a second run in the child.
        ours, theirs = socket.socketpair()
        try:
            self._process = subprocess.Popen(
                [sys.executable, "-m", "service.detection.child", str(theirs.fileno())],
                pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL)
        finally:
            theirs.close()
        self._conn = Connection(ours.detach())
        self._conn.send((config.model_dump_json(), discrete))
        self.epoch = 0
        self._buffer: list[tuple[int, GuardRecord]] = []
        # batches handed over and not yet answered, oldest first: (epoch, records)
        self._in_flight: deque[tuple[int, list[tuple[int, GuardRecord]]]] = deque()
        self._found: list[LateFinding] = []
        self._last_cleared: tuple[int, GuardRecord] | None = None  # the checker's `prev`
        # the newest frame cleared whose findings `poll` has handed out (train_on="checked")
        self.released_frame = -1
        self.lags: deque[int] = deque(maxlen=100_000)  # frames from a record to its verdict
        self._frame_now = 0
        self.failure: DetectorFailed | None = None  # once failed, it stays failed
        kind, detail = self._receive(wait=True, what="starting")
        if kind != "ready":
            raise DetectorFailed(f"detector process did not start: {detail}")

    # --- the step loop ------------------------------------------------------------------

    def submit(self, frame: int, record: GuardRecord) -> None:
        if self.failure is not None:
            raise self.failure
        self._frame_now = frame
        self._buffer.append((frame, record))
        if len(self._buffer) >= self.lag:
            self._hand_over()
        while len(self._in_flight) > 2:  # back-pressure: at most two batches behind
            self._handle(*self._receive(wait=True, what="catching up"))

    def poll(self) -> list[LateFinding]:
        """Findings that came back since the last call (of the current epoch)."""
        if self.failure is not None:
            raise self.failure
        while self._conn.poll(0):
            self._handle(*self._receive(wait=False, what="polling"))
        found, self._found = self._found, []
        if self._last_cleared is not None:  # what the caller acts on now is cleared too
            self.released_frame = self._last_cleared[0]
        return [f for f in found if f.epoch == self.epoch]

    def drain(self) -> list[LateFinding]:
        """Hand over what is buffered and wait for every verdict (a clean stop). After a
        failure already raised: nothing (the records stay unchecked, a checkpoint keeps
        them)."""
        if self.failure is not None:
            return []
        self._hand_over()
        while self._in_flight:
            self._handle(*self._receive(wait=True, what="draining"))
        return self.poll()

    def restart_epoch(self) -> None:
        """A restore threw the newest history away: what is buffered or in flight belongs to
        it and is never acted on (the next record is a fresh episode's reset)."""
        self.epoch += 1
        self._buffer = []
        self._last_cleared = None
        self.released_frame = -1  # the frames moved: wait for the next verdict

    def unchecked(self) -> list[tuple[int, GuardRecord]]:
        """Records not yet cleared, in order, of the current epoch."""
        out = [r for epoch, batch in self._in_flight if epoch == self.epoch for r in batch]
        return out + self._buffer

    def unchecked_with_prime(self) -> list[tuple[int, GuardRecord]]:
        """`unchecked`, preceded by the last cleared record (what the first is compared
        with), or [] when everything is cleared."""
        pending = self.unchecked()
        if not pending:
            return []
        if self._last_cleared is None or pending[0][1].action is None:
            return pending  # it begins with a reset: compared with nothing before it
        return [self._last_cleared, *pending]

    def close(self) -> None:
        if self._process.poll() is None:
            with contextlib.suppress(BrokenPipeError, OSError):  # it may be exiting already
                self._conn.send(None)
            with contextlib.suppress(subprocess.TimeoutExpired):
                self._process.wait(timeout=5)
        if self._process.poll() is None:
            self._process.kill()
            self._process.wait()
        self._conn.close()

    @property
    def pid(self) -> int:
        return self._process.pid

    # --- internals ------------------------------------------------------------------------

    def _hand_over(self) -> None:
        if not self._buffer:
            return
        batch, self._buffer = self._buffer, []
        try:
            self._conn.send((self.epoch, records.pack(batch, *self._sizes)))
        except (BrokenPipeError, OSError) as exc:
            raise self._failure("handing over frames", str(exc)) from exc
        self._in_flight.append((self.epoch, batch))

    def _receive(self, wait: bool, what: str) -> tuple[str, Any]:
        while wait and not self._conn.poll(_POLL_S):
            if self._process.poll() is not None:
                raise self._failure(what, "the process is gone")
        try:
            return self._conn.recv()  # type: ignore[no-any-return]
        except (EOFError, OSError) as exc:
            raise self._failure(what, str(exc) or type(exc).__name__) from exc

    def _handle(self, kind: str, detail: Any) -> None:
        if kind == "error":
            raise self._failure("checking", detail)
        if kind != "checked":
            raise self._failure("checking", f"unexpected reply {kind!r}")
        epoch, _, found = detail
        _, batch = self._in_flight.popleft()
        if epoch == self.epoch:
            self.lags.extend(self._frame_now - frame for frame, _ in batch)
            self._last_cleared = batch[-1]
        self._found += found

    def _failure(self, what: str, detail: str) -> DetectorFailed:
        with contextlib.suppress(subprocess.TimeoutExpired):
            self._process.wait(timeout=1)
        pending = self.unchecked()
        first = pending[0][0] if pending else None
        self.failure = DetectorFailed(
            f"detector process failed while {what} (exit code {self._process.returncode}): "
            f"{detail}; {len(pending)} frames unchecked from frame {first}")
        return self.failure


def lag_summary(lags: Sequence[int]) -> dict[str, float]:
    """Detection lag in frames: median, p90, p99, max."""
    if not lags:
        return {}
    import numpy as np

    a = np.asarray(lags)
    return {"median": float(np.median(a)), "p90": float(np.percentile(a, 90)),
            "p99": float(np.percentile(a, 99)), "max": float(a.max()), "n": float(a.size)}


"""The progress line of a long run: one line on stderr, rewritten in place, only when stderr
is a terminal (never in a log file or a pipe), at most ``1 / period`` times per wall second.

    sim: t 42.3 s  step 3/5 ring  x12.4 real time
    campaign: 37/200 episodes  2 failed  3.1 episodes/min
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO


class ProgressLine:
    """One line on ``stream`` (default sys.stderr) rewritten in place at most once per
    ``period`` wall s; enabled (None: when ``stream`` is a terminal). The line a rate limit
    held back is kept and written by ``close``, so the line always ends on the last state."""

    def __init__(
        self, *, stream: TextIO | None = None, enabled: bool | None = None, period: float = 0.5
    ) -> None:
        self.stream = sys.stderr if stream is None else stream
        if enabled is None:
            isatty = getattr(self.stream, "isatty", None)
            enabled = bool(isatty()) if callable(isatty) else False
        self.enabled = enabled
        self.period = period
        self.updates = 0  # lines written
        self._wall0 = time.monotonic()
        self._next = self._wall0
        # the newest line offered and not yet written (made when written: rates are current)
        self._pending: Callable[[], str] | None = None

    def offer(self, line: Callable[[], str]) -> None:
        """Write ``line()`` now if the period has passed, else keep it for later."""
        if not self.enabled:
            return
        now = time.monotonic()
        if now < self._next:
            self._pending = line
            return
        self._next = now + self.period
        self._put(line())

    def _put(self, text: str) -> None:
        self._pending = None
        # carriage return, the line, erase to its end: one line updated in place
        self.stream.write(f"\r{text}\x1b[K")
        self.stream.flush()
        self.updates += 1

    def close(self) -> None:
        """Bring the line up to the last state offered (a run that ended between two updates
        still shows where it ended), then end it (the next output starts on a line of its
        own)."""
        if self.enabled and self._pending is not None:
            self._put(self._pending())
        if self.enabled and self.updates:
            self.stream.write("\n")
            self.stream.flush()
        self.enabled = False


class Progress(ProgressLine):
    """A run's progress. Args: label: what runs ("sim", "lab"); stream: default sys.stderr;
    enabled: None (default) when ``stream`` is a terminal; period: s of wall time between two
    updates."""

    def __init__(
        self,
        label: str,
        *,
        stream: TextIO | None = None,
        enabled: bool | None = None,
        period: float = 0.5,
    ) -> None:
        super().__init__(stream=stream, enabled=enabled, period=period)
        self.label = label
        self._time0: float | None = None

    def update(self, t: float, step: int, steps: int, step_name: str = "") -> None:
        """The run is at time t (s of its clock) in show step ``step`` (-1: none) of
        ``steps``; writes at most once per ``period``."""
        if not self.enabled:
            return
        if self._time0 is None:
            self._time0 = t
        self.offer(lambda: self._line(t, step, steps, step_name))

    def _line(self, t: float, step: int, steps: int, step_name: str) -> str:
        t0 = t if self._time0 is None else self._time0
        wall = time.monotonic() - self._wall0
        rate = (t - t0) / wall if wall > 0 else 0.0
        where = f"step {step + 1}/{steps} {step_name}".rstrip() if step >= 0 else "no step yet"
        return f"{self.label}: t {t:.1f} s  {where}  x{rate:.1f} real time"

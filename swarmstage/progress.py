"""The progress line of a long run: one line on stderr, rewritten in place, only when stderr
is a terminal (never in a log file or a pipe), at most ``1 / period`` times per wall second.

    sim: t 42.3 s  step 3/5 ring  x12.4 real time
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """Args: label: what runs ("sim", "lab"); stream: default sys.stderr; enabled: None
    (default) when ``stream`` is a terminal; period: s of wall time between two updates."""

    def __init__(
        self,
        label: str,
        *,
        stream: TextIO | None = None,
        enabled: bool | None = None,
        period: float = 0.5,
    ) -> None:
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        if enabled is None:
            isatty = getattr(self.stream, "isatty", None)
            enabled = bool(isatty()) if callable(isatty) else False
        self.enabled = enabled
        self.period = period
        self.updates = 0  # lines written
        self._wall0 = time.monotonic()
        self._time0: float | None = None
        self._next = self._wall0

    def update(self, t: float, step: int, steps: int, step_name: str = "") -> None:
        """The run is at time t (s of its clock) in show step ``step`` (-1: none) of
        ``steps``; writes at most once per ``period``."""
        if not self.enabled:
            return
        now = time.monotonic()
        if self._time0 is None:
            self._time0 = t
        if now < self._next:
            return
        self._next = now + self.period
        wall = now - self._wall0
        rate = (t - self._time0) / wall if wall > 0 else 0.0
        where = f"step {step + 1}/{steps} {step_name}".rstrip() if step >= 0 else "no step yet"
        line = f"{self.label}: t {t:.1f} s  {where}  x{rate:.1f} real time"
        # carriage return, the line, erase to its end: one line updated in place
        self.stream.write(f"\r{line}\x1b[K")
        self.stream.flush()
        self.updates += 1

    def close(self) -> None:
        """End the line (the next output starts on a line of its own)."""
        if self.enabled and self.updates:
            self.stream.write("\n")
            self.stream.flush()
        self.enabled = False

"""Per-stage timing of one frame, for ``swarmstage bench`` (off unless a clock is given).

``StageClock.start()`` opens a frame, ``lap(name)`` charges the time since the previous lap (or
the start) to ``name``; ``seconds`` maps each stage to its time in this frame, s. The clock is
any ``() -> float`` in seconds: ``time.thread_time`` (the calling thread's CPU time: what a
shared, loaded machine does not inflate) by default.
"""

from __future__ import annotations

import time
from collections.abc import Callable


class StageClock:
    """Times the stages of one frame (module docstring)."""

    def __init__(self, clock: Callable[[], float] = time.thread_time) -> None:
        self.clock = clock
        self.seconds: dict[str, float] = {}
        self._last = 0.0

    def start(self) -> None:
        self.seconds = {}
        self._last = self.clock()

    def lap(self, name: str) -> None:
        now = self.clock()
        self.seconds[name] = self.seconds.get(name, 0.0) + (now - self._last)
        self._last = now

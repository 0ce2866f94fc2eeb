"""The camera node: frames from a live camera or a recording onto ``camera/frame``.

The same SSFR frames whatever the source (``tracker.frames.open_source``). Every FrameMsg carries
a monotonic stamp (s, ``time.monotonic()``), the lab PC's clock:

- OpenCV camera (``tracker.frames.LiveCameraSource``): the grabber's stamp, taken right after
  the grab; the frame number is the grab counter (gaps = frames the node was too slow for);
- Basler camera (``tracker.pylon_source.PylonSource``): the camera's frame counter from the run's
  first frame (gaps = dropped frames, counted), the camera clock mapped onto the host's or the
  host's arrival stamp; a lost camera is reopened by the source while the node publishes
  nothing (the planner's stale-pose rule stops the robots), and the run goes on;
- recording (``tracker.frames.RecordingSource``): played at its own pace. Frame k is due at
  ``t0 + (stamp_k - stamp_0)`` (t0: monotonic time the first frame went out) and carries that
  due time as its stamp, so the intervals the tracker sees are exactly the recorded ones. A
  frame more than ``max_lag`` s overdue when it has been read is dropped (counted in
  ``late``), as a live camera drops the frames its consumer is too slow for. With ``loop`` the
  recording starts over when it ends, stamps and frame numbers continuing one frame period
  later (a recording whose length is a whole number of LED code cycles loops seamlessly).

A frame that is not a (height, width) uint8 image is counted in ``bad``, logged (rate-limited)
and skipped; the sources count their own unreadable frames in ``source.skipped``. The node never
raises on bad input; when the source ends, :meth:`CameraNode.run` returns (``ended`` is set).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Iterator
from typing import Any

import numpy as np

from swarmstage.messages import FrameMsg
from swarmstage.node import Node, RateLimitedLog
from tracker.frames import Frame, FrameError, RecordingSource, validate_frame

log = logging.getLogger(__name__)


class CameraNode:
    """Args:
    node: the bus node (publishes ``node.keys.frame``, drop-when-congested: a late frame is
        worth nothing).
    source: a FrameSource: a RecordingSource, or a live one with ``read(timeout)`` and
        ``ended`` (LiveCameraSource, PylonSource); the node closes it.
    width, height: px, the size every frame must have (the camera config's).
    loop: recordings only: start over at the end.
    max_lag: recordings only: s a frame may be overdue before it is dropped.
    """

    def __init__(
        self,
        node: Node,
        source: Any,
        *,
        width: int,
        height: int,
        loop: bool = False,
        max_lag: float = 0.1,
    ) -> None:
        self.node = node
        self.source = source
        self.width = int(width)
        self.height = int(height)
        self.loop = bool(loop) and isinstance(source, RecordingSource)
        self.max_lag = float(max_lag)
        self.published = 0
        self.bad = 0  # frames of the wrong size / type: counted, logged, skipped
        self.late = 0  # recording frames dropped for being overdue
        self.loops = 0  # times a looped recording started over
        self.last_stamp: float | None = None
        self.ended = threading.Event()
        self._ratelog = RateLimitedLog(log)
        node.advertise(node.keys.frame, drop_when_congested=True)

    # ------------------------------------------------------------------ frames
    def frames(self, stop: threading.Event) -> Iterator[Frame]:
        """Frames with monotonic stamps, paced like the camera (module docstring)."""
        if isinstance(self.source, RecordingSource):
            yield from self._recording(stop)
            return
        src = self.source
        while not stop.is_set():
            frame = src.read(0.1)
            if frame is not None:
                yield frame
            elif src.ended:
                return

    def _recording(self, stop: threading.Event) -> Iterator[Frame]:
        src = self.source
        assert isinstance(src, RecordingSource)
        stamps = src.stamps
        period = float(np.median(np.diff(stamps))) if stamps.size > 1 else 1.0 / 30.0
        span = float(stamps[-1] - stamps[0]) + period  # one pass, s
        frames_per_pass = int(src.indices[-1]) + 1
        s0 = float(stamps[0])
        t0: list[float] = []  # monotonic time of the recording's stamp s0, set by frame 1

        def due_of(stamp: float) -> float:
            rel = stamp - s0 + self.loops * span
            if not t0:
                t0.append(time.monotonic() - rel)
            return t0[0] + rel

        def on_time(_index: int, stamp: float) -> bool:
            # decided before the frame is decoded: a late frame costs no decode, so a player
            # that fell behind (a loaded machine) catches up instead of staying behind
            if time.monotonic() - due_of(stamp) > self.max_lag:
                self.late += 1
                return False
            return True

        while not stop.is_set():
            for frame in src.select(on_time):
                if stop.is_set():
                    return
                due = due_of(frame.stamp)
                left = due - time.monotonic()
                if left > 0 and stop.wait(left):
                    return
                yield Frame(frame.index + self.loops * frames_per_pass, due, frame.image)
            if not self.loop or src.frames == 0:
                return
            self.loops += 1

    def publish(self, frame: Frame) -> bool:
        """Check and publish one frame; False (counted, logged) when it is bad."""
        try:
            image = validate_frame(frame.image, self.width, self.height)
            msg = FrameMsg(int(frame.index) & 0xFFFFFFFF, float(frame.stamp), image)
        except (FrameError, ValueError) as e:
            self.bad += 1
            self._ratelog(logging.WARNING, "bad", f"camera: frame {frame.index} skipped: {e}")
            return False
        self.node.publish(self.node.keys.frame, msg)
        self.published += 1
        self.last_stamp = msg.stamp
        return True

    def run(self, stop: threading.Event) -> None:
        """Publish frames until ``stop`` is set or the source ends (then ``ended`` is set)."""
        try:
            for frame in self.frames(stop):
                if stop.is_set():
                    break
                self.publish(frame)
        finally:
            if not stop.is_set():
                log.warning(
                    "camera: source ended after %d frames (%d bad, %d late, %d unreadable)",
                    self.published, self.bad, self.late, self.source.skipped,
                )  # fmt: skip
            self.ended.set()

    def stats(self) -> dict[str, Any]:
        """The camera's figures for the run's summary: the source's counters (frames, dropped,
        reconnects, longest gap, stamps, ...) and the node's (published, bad, late)."""
        out: dict[str, Any] = dict(self.source.stats()) if hasattr(self.source, "stats") else {}
        out.update(published=self.published, bad=self.bad, late=self.late)
        return out

    def close(self) -> None:
        self.source.close()

"""What a lab camera is asked to do, and the bookkeeping every live source shares
(docs/lab.md, "The camera").

- :class:`CameraSettings`: the ``[camera]`` keys of a lab config (each optional). A source
  applies the ones given and reads them back from the device (a value the device rounds is
  reported as set); a key a source cannot honour raises :class:`CameraError` naming the key and
  the source.
- :class:`ClockFit`: the camera's tick counter mapped onto the host's monotonic clock by a running
  robust linear fit (offset and drift) over the last ``window`` seconds of frames.
- :class:`FrameCounter`: frame numbers from the camera's own counter, counted from the run's
  first frame (a frame the host skipped leaves a gap, counted in ``dropped``), continued across
  a reconnect (the device's counter restarts; the numbers go on after the outage's length in
  frames).

Pure numpy: no SDK import here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from tracker.frames import FrameError

PIXEL_FORMATS = ("Mono8", "Mono12")
TRIGGERS = ("free", "line1")
STAMPS = ("camera", "host")


class CameraError(FrameError):
    """A camera cannot be opened, or cannot do what it was asked (the message names the source
    and, for a setting, the key)."""


@dataclass(frozen=True)
class CameraSettings:
    """The ``[camera]`` device keys (None: leave the device's own value).

    exposure_us: exposure time, microseconds (> 0); gain_db: analogue gain, dB (>= 0);
    frame_rate: frames per second (> 0, free-running); pixel_format: "Mono8" or "Mono12"
    (12-bit pixels read as 16-bit words 0..4095; the frames handed on are their top 8 bits);
    roi: (x, y, w, h) px on the sensor; trigger: "free" (free-running) or "line1" (a frame per
    hardware trigger on input line 1); stamps: "camera" (the camera's clock mapped onto the
    host's, :class:`ClockFit`) or "host" (the host's monotonic clock when a frame arrives);
    emulator_images: a folder whose image files the pylon camera emulator serves in name order
    (the emulator only; a recording folder's frames.csv is left out).
    """

    exposure_us: float | None = None
    gain_db: float | None = None
    frame_rate: float | None = None
    pixel_format: str | None = None
    roi: tuple[int, int, int, int] | None = None
    trigger: str | None = None
    stamps: str | None = None
    emulator_images: str | None = None

    def __post_init__(self) -> None:
        def bad(key: str, why: str) -> CameraError:
            return CameraError(f"camera setting {key}: {why}")

        for key in ("exposure_us", "frame_rate"):
            v = getattr(self, key)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise bad(key, f"must be a number > 0, got {v!r}")
        if self.gain_db is not None and not (
            isinstance(self.gain_db, (int, float)) and math.isfinite(self.gain_db)
        ):
            raise bad("gain_db", f"must be a number, got {self.gain_db!r}")
        if self.gain_db is not None and self.gain_db < 0:
            raise bad("gain_db", f"must be >= 0 dB, got {self.gain_db}")
        for key, choices in (
            ("pixel_format", PIXEL_FORMATS),
            ("trigger", TRIGGERS),
            ("stamps", STAMPS),
        ):
            v = getattr(self, key)
            if v is not None and v not in choices:
                raise bad(key, f"must be one of {', '.join(map(repr, choices))}, got {v!r}")
        if self.roi is not None:
            r = self.roi
            if (
                not isinstance(r, (tuple, list))
                or len(r) != 4
                or not all(isinstance(x, int) and not isinstance(x, bool) for x in r)
                or r[0] < 0
                or r[1] < 0
                or r[2] <= 0
                or r[3] <= 0
            ):
                raise bad("roi", f"must be [x, y, w, h] integers, x, y >= 0, w, h > 0, got {r!r}")
            object.__setattr__(self, "roi", tuple(int(x) for x in r))
        if self.emulator_images is not None and not Path(self.emulator_images).is_dir():
            raise bad("emulator_images", f"{self.emulator_images}: not a folder")

    def given(self) -> dict[str, object]:
        """The keys that are set, in declaration order."""
        return {
            f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not None
        }

    @property
    def bits(self) -> int:
        """Bits per pixel the device delivers (8 or 12)."""
        return 12 if self.pixel_format == "Mono12" else 8


def refuse(settings: CameraSettings, source: str, kind: str, allowed: dict[str, object]) -> None:
    """Raise CameraError for the first given key a ``kind`` source cannot honour: a key not in
    ``allowed``, or one whose value is not the one ``allowed`` maps it to (None: any value)."""
    for key, value in settings.given().items():
        if key not in allowed:
            raise CameraError(f"{source}: camera setting {key}: a {kind} source cannot set it")
        want = allowed[key]
        if want is not None and value != want:
            raise CameraError(
                f"{source}: camera setting {key} = {value!r}: a {kind} source can only do {want!r}"
            )


# -------------------------------------------------------------------------------- clock


class ClockFit:
    """Camera ticks -> host monotonic seconds: ``host ~ offset + drift * (tick - tick0)`` fitted
    over the frames of the last ``window`` s.

    Each frame gives one pair (tick, host arrival time). The arrival time is the capture time
    plus a transfer delay that varies (and now and then a long one: a busy host); the fit is a
    least-squares line refitted four times on the arrivals at or below the median residual
    (the delay only ever adds: the fit follows the quick arrivals), so late ones do not pull it.
    :meth:`map` gives a tick's host time on the current fit; ``residual`` is the RMS (s) of the
    kept points about it; ``ppm`` the camera clock's rate against the host's, parts per million
    (0: same rate).
    With fewer than ``min_points`` pairs the mapping is the first pair's offset at ``nominal``
    seconds per tick.
    """

    def __init__(
        self,
        *,
        window: float = 5.0,
        nominal: float = 1e-9,
        min_points: int = 8,
        refit_every: int = 8,
    ) -> None:
        self.window = float(window)
        self.nominal = float(nominal)
        self.min_points = int(min_points)
        self.refit_every = int(refit_every)
        self._ticks: list[float] = []
        self._host: list[float] = []
        self.tick0: float | None = None
        self.offset = 0.0
        self.drift = self.nominal
        self.residual = math.nan
        self.points = 0
        self._since = 0

    def reset(self) -> None:
        """Forget every pair (a reconnected camera's clock starts again)."""
        self.__init__(  # type: ignore[misc]
            window=self.window,
            nominal=self.nominal,
            min_points=self.min_points,
            refit_every=self.refit_every,
        )

    @property
    def ppm(self) -> float:
        return (self.drift / self.nominal - 1.0) * 1e6

    def add(self, tick: int, host: float) -> float:
        """Add one frame's (camera tick, host arrival s); return the frame's host stamp (s)."""
        if self.tick0 is None:
            self.tick0 = float(tick)
            self.offset = float(host)
        t = float(tick) - self.tick0
        self._ticks.append(t)
        self._host.append(float(host))
        # keep the last `window` seconds (in camera time)
        span = self.window / self.drift
        cut = 0
        while cut < len(self._ticks) and self._ticks[-1] - self._ticks[cut] > span:
            cut += 1
        if cut:
            del self._ticks[:cut]
            del self._host[:cut]
        self._since += 1
        if len(self._ticks) >= self.min_points and (
            self._since >= self.refit_every or self.points < self.min_points
        ):
            self._fit()
            self._since = 0
        return self.map(tick)

    def map(self, tick: int) -> float:
        """Host monotonic time (s) of camera tick ``tick`` on the current fit."""
        assert self.tick0 is not None, "no pair yet"
        return self.offset + self.drift * (float(tick) - self.tick0)

    def _fit(self) -> None:
        x = np.asarray(self._ticks)
        y = np.asarray(self._host)
        xm = x.mean()
        keep = np.ones(x.size, dtype=bool)
        for _ in range(4):
            # the transfer delay only ever adds: refit on the earlier half of the arrivals
            xs, ys = x[keep] - xm, y[keep]
            den = float(np.dot(xs - xs.mean(), xs - xs.mean()))
            b = float(np.dot(xs - xs.mean(), ys - ys.mean()) / den) if den > 0 else self.drift
            a = float(ys.mean() - b * xs.mean())
            r = y - (a + b * (x - xm))
            keep = r <= np.median(r)
        self.drift = b
        self.offset = a - b * xm  # host at tick0
        self.residual = float(np.sqrt(np.mean(np.square(r[keep] - r[keep].mean()))))
        self.points = int(keep.sum())


# -------------------------------------------------------------------------------- numbering


class FrameCounter:
    """Frame numbers from a device counter (``BlockID``-like), from 0 at the run's first frame.

    ``number(counter, host)`` returns the frame's number: the counter's advance since the first
    frame, so frames the host missed leave a gap (``dropped`` counts them). A counter that wraps
    (``bits``) is unwrapped; one that goes back without wrapping is a restart (logged by the
    caller; the numbering goes on from the last number + 1). After :meth:`reconnected` the next
    frame's number is the last one + the outage's length in frame periods (at least 1), so the
    numbers stay increasing and the outage shows as a gap (counted in ``lost``, not
    ``dropped``).
    """

    def __init__(self, *, bits: int = 64) -> None:
        self.modulus = 1 << int(bits)
        self.last_counter: int | None = None
        self.last: int = -1
        self.dropped = 0
        self.lost = 0
        self.restarts = 0
        self._resume: int | None = None

    def reconnected(self, outage_s: float, frame_period: float) -> None:
        """The device was reopened after ``outage_s`` s without frames."""
        periods = max(1, int(round(outage_s / frame_period))) if frame_period > 0 else 1
        self._resume = periods
        self.last_counter = None

    def number(self, counter: int) -> int:
        counter = int(counter)
        if self.last_counter is None:
            if self.last < 0:
                n = 0
            else:
                step = self._resume or 1
                self.lost += step - 1
                n = self.last + step
            self._resume = None
        else:
            delta = (counter - self.last_counter) % self.modulus
            if delta == 0 or delta > self.modulus // 2:  # went back: a restart, not a wrap
                self.restarts += 1
                delta = 1
            self.dropped += delta - 1
            n = self.last + delta
        self.last_counter = counter
        self.last = n
        return n

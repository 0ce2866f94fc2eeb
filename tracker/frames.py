"""Frames and frame sources: a recording (PNG folder or lossless video) or a live camera
(OpenCV here; a Basler camera in :mod:`tracker.pylon_source`; :func:`open_source` picks one from
a spec and the ``[camera]`` settings, :mod:`tracker.camera_settings`).

A :class:`Frame` is one monochrome uint8 image (H, W) with its index and time stamp (s). Sources
are iterables of frames with ``close()``, usable as context managers, and count what they hand out
(``frames``) and what they had to drop as bad input (``skipped``, each one logged with its reason).

Recording layout (docs/architecture.md section 11):

- a folder holding ``frames.csv`` (header ``index,stamp``; one row per frame, index an integer,
  stamp in seconds) and ``frame_000000.png``, ``frame_000001.png``, ... named by that index
  (``frame_{index:06d}.png``, 8-bit single-channel PNG), or ``frame_{index:06d}.jpg`` (JPEG, as
  an MJPEG USB camera delivers them; a frame is read from its ``.png`` when there is one);
- a lossless video file (``.mkv``/``.avi``, FFV1, 8-bit grey) with the sidecar CSV next to it,
  named ``<video stem>.csv`` (``run.mkv`` -> ``run.csv``; ``run.mkv.csv`` is accepted too). Row k of
  the sidecar belongs to the k-th frame of the video.

A missing or garbled sidecar raises :class:`RecordingError` (a :class:`FrameError`) naming the file
and line. A frame that cannot be read, or has the wrong size or type, is counted in ``skipped``,
logged (``logging`` logger ``tracker.frames``) and skipped.
"""

from __future__ import annotations

import csv
import logging
import math
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np

log = logging.getLogger(__name__)

VIDEO_SUFFIXES = (".mkv", ".avi")
SIDECAR_NAME = "frames.csv"
SIDECAR_HEADER = ("index", "stamp")


IMAGE_SUFFIXES = (".png", ".jpg")


def png_name(index: int) -> str:
    """File name of frame ``index`` inside a PNG recording folder."""
    return f"frame_{index:06d}.png"


def jpg_name(index: int) -> str:
    """File name of frame ``index`` inside a JPEG recording folder."""
    return f"frame_{index:06d}.jpg"


class FrameError(ValueError):
    """A frame (or a recording's structure) is unusable; the message says why."""


class RecordingError(FrameError):
    """A recording cannot be read at all: missing/garbled sidecar, unopenable video."""


@dataclass(frozen=True)
class Frame:
    """One camera frame: ``index`` (frame counter of its source), ``stamp`` (s, monotonic wall
    time live, simulated time in simulation, the sidecar's stamp in a recording) and ``image``
    (H, W) uint8, row 0 at the top."""

    index: int
    stamp: float
    image: np.ndarray


def validate_frame(image: Any, width: int | None = None, height: int | None = None) -> np.ndarray:
    """Check that ``image`` is a (height, width) uint8 array; return it (C-contiguous).

    Raises FrameError with the reason: not an array, not 2-D (a 3-channel colour image is named as
    such), wrong dtype, wrong size.
    """
    if image is None:
        raise FrameError("no image (None): unreadable frame")
    if not isinstance(image, np.ndarray):
        raise FrameError(f"image must be a numpy array, got {type(image).__name__}")
    if image.ndim == 3 and image.shape[2] in (3, 4):
        raise FrameError(
            f"image has {image.shape[2]} channels (shape {image.shape}): a colour image; "
            "frames must be single-channel (monochrome) uint8"
        )
    if image.ndim != 2:
        raise FrameError(f"image must be 2-D (H, W), got shape {image.shape}")
    if image.dtype != np.uint8:
        raise FrameError(f"image must be uint8, got {image.dtype}")
    h, w = image.shape
    if (width is not None and w != width) or (height is not None and h != height):
        raise FrameError(f"image is {w}x{h} px, expected {width}x{height}")
    return np.ascontiguousarray(image)


class FrameSource(Protocol):
    """What every source offers: iteration over frames, counters and ``close()``."""

    frames: int
    skipped: int

    def __iter__(self) -> Iterator[Frame]: ...

    def close(self) -> None: ...


# -------------------------------------------------------------------------------- recordings


def read_sidecar(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Parse a ``frames.csv`` sidecar: (n,) int64 indices (strictly increasing, >= 0) and
    (n,) float64 stamps (finite, non-decreasing, s). Raises RecordingError naming file and line."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RecordingError(f"{path}: sidecar not found (expected header 'index,stamp')") from None
    except (OSError, UnicodeDecodeError) as e:
        raise RecordingError(f"{path}: cannot read sidecar: {e}") from None
    rows = list(csv.reader(text.splitlines()))
    if not rows or tuple(c.strip() for c in rows[0]) != SIDECAR_HEADER:
        got = ",".join(rows[0]) if rows else "(empty file)"
        raise RecordingError(f"{path}: line 1: header must be 'index,stamp', got {got!r}")
    indices: list[int] = []
    stamps: list[float] = []
    for line, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != 2:
            raise RecordingError(f"{path}: line {line}: expected 2 columns, got {len(row)}")
        try:
            index = int(row[0])
            stamp = float(row[1])
        except ValueError:
            raise RecordingError(
                f"{path}: line {line}: index must be an integer and stamp a number, got {row}"
            ) from None
        if index < 0 or not math.isfinite(stamp):
            raise RecordingError(f"{path}: line {line}: bad index {index} or stamp {stamp}")
        if indices and index <= indices[-1]:
            raise RecordingError(
                f"{path}: line {line}: index {index} not greater than the previous {indices[-1]}"
            )
        if stamps and stamp < stamps[-1]:
            raise RecordingError(
                f"{path}: line {line}: stamp {stamp} earlier than the previous {stamps[-1]}"
            )
        indices.append(index)
        stamps.append(stamp)
    if not indices:
        raise RecordingError(f"{path}: sidecar lists no frames")
    return np.array(indices, dtype=np.int64), np.array(stamps, dtype=np.float64)


def sidecar_for(video: str | Path) -> Path:
    """The sidecar of a video file: ``<stem>.csv`` next to it, or ``<name>.csv`` if only that
    exists. Raises RecordingError when neither exists."""
    video = Path(video)
    candidates = (video.with_suffix(".csv"), video.with_name(video.name + ".csv"))
    for c in candidates:
        if c.is_file():
            return c
    raise RecordingError(
        f"{video}: sidecar not found (looked for {candidates[0].name} and {candidates[1].name})"
    )


def _to_mono(image: np.ndarray) -> np.ndarray:
    """Video decoders hand 3-channel BGR even for grey video; accept it when the channels agree."""
    if image is not None and image.ndim == 3 and image.shape[2] == 3:
        b = image[:, :, 0]
        if np.array_equal(b, image[:, :, 1]) and np.array_equal(b, image[:, :, 2]):
            return np.ascontiguousarray(b)
    return image


class RecordingSource:
    """Frames of a recording (module docstring): a PNG/JPEG folder or a lossless video + sidecar.

    ``width``/``height`` (px) fix the expected size; when left out, the first good frame sets it.
    Iterating twice replays the recording from the start. ``len()`` = rows of the sidecar.
    """

    def __init__(
        self, path: str | Path, *, width: int | None = None, height: int | None = None
    ) -> None:
        self.path = Path(path)
        self.width = width
        self.height = height
        self.frames = 0
        self.skipped = 0
        if self.path.is_dir():
            self.kind = "png"
            self.sidecar = self.path / SIDECAR_NAME
        elif self.path.is_file():
            if self.path.suffix.lower() not in VIDEO_SUFFIXES:
                raise RecordingError(
                    f"{self.path}: not a recording (a folder with {SIDECAR_NAME}, or a "
                    f"{'/'.join(VIDEO_SUFFIXES)} video)"
                )
            self.kind = "video"
            self.sidecar = sidecar_for(self.path)
        else:
            raise RecordingError(f"{self.path}: recording not found")
        self.indices, self.stamps = read_sidecar(self.sidecar)
        self._cap: cv2.VideoCapture | None = None

    def __len__(self) -> int:
        return int(self.indices.size)

    def __enter__(self) -> RecordingSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None

    def stats(self) -> dict[str, Any]:
        """Counters for the run's summary."""
        return {"source": str(self.path), "frames": self.frames, "skipped": self.skipped}

    def _skip(self, index: int, reason: str) -> None:
        self.skipped += 1
        log.warning("%s: frame %d skipped: %s", self.path, index, reason)

    def _accept(self, index: int, stamp: float, image: Any) -> Frame | None:
        try:
            image = validate_frame(image, self.width, self.height)
        except FrameError as e:
            self._skip(index, str(e))
            return None
        if self.width is None or self.height is None:
            self.height, self.width = image.shape
        self.frames += 1
        return Frame(int(index), float(stamp), image)

    def __iter__(self) -> Iterator[Frame]:
        return self.select(None)

    def select(self, keep: Callable[[int, float], bool] | None) -> Iterator[Frame]:
        """The frames for which ``keep(index, stamp)`` is true, in order; the others are passed
        over without decoding (a player that has fallen behind catches up at once instead of
        spending a decode on every frame it then drops). ``None`` keeps every frame."""
        if self.kind == "png":
            yield from self._iter_png(keep)
        else:
            yield from self._iter_video(keep)

    def _iter_png(self, keep: Callable[[int, float], bool] | None) -> Iterator[Frame]:
        for index, stamp in zip(self.indices.tolist(), self.stamps.tolist(), strict=True):
            if keep is not None and not keep(index, stamp):
                continue
            file = self.path / png_name(index)
            if not file.is_file():
                jpg = self.path / jpg_name(index)
                if not jpg.is_file():
                    self._skip(index, f"{file.name} (or .jpg) missing")
                    continue
                file = jpg
            image = cv2.imread(str(file), cv2.IMREAD_UNCHANGED)
            if image is None:
                self._skip(index, f"{file.name} is not a readable image")
                continue
            frame = self._accept(index, stamp, image)
            if frame is not None:
                yield frame

    def _iter_video(self, keep: Callable[[int, float], bool] | None) -> Iterator[Frame]:
        self.close()
        cap = cv2.VideoCapture(str(self.path))
        if not cap.isOpened():
            raise RecordingError(f"{self.path}: cannot open the video")
        self._cap = cap
        try:
            for k, (index, stamp) in enumerate(
                zip(self.indices.tolist(), self.stamps.tolist(), strict=True)
            ):
                if keep is not None and not keep(index, stamp):
                    ok, image = cap.grab(), None  # advance without decoding
                else:
                    ok, image = cap.read()
                if not ok:
                    missing = len(self) - k
                    self.skipped += missing
                    log.warning(
                        "%s: video ends after %d frames, %s lists %d: %d skipped",
                        self.path, k, self.sidecar.name, len(self), missing,
                    )  # fmt: skip
                    return
                if image is None:
                    continue
                frame = self._accept(index, stamp, _to_mono(image))
                if frame is not None:
                    yield frame
            if cap.grab():
                log.warning(
                    "%s: video has more frames than the %d rows of %s; the rest are ignored",
                    self.path, len(self), self.sidecar.name,
                )  # fmt: skip
        finally:
            self.close()


# -------------------------------------------------------------------------------- live camera


class LiveCameraSource:
    """A live camera through ``cv2.VideoCapture`` that always hands the newest frame.

    ``device`` is a camera index (``0``), a device path (``/dev/video0``) or anything else
    VideoCapture opens (a video file is handy for tests). On open it asks for ``width`` x ``height``
    at ``fps``, a 1-frame driver buffer (``CAP_PROP_BUFFERSIZE``) and, if ``exposure`` is given,
    manual exposure (``CAP_PROP_AUTO_EXPOSURE`` off, ``CAP_PROP_EXPOSURE`` = exposure in the
    backend's units, e.g. V4L2: 100 us steps); ``exposure_manual`` says whether the backend took it.

    A grabber thread grabs continuously, stamps each frame with ``time.monotonic()`` right after
    the grab, converts colour to grey and keeps only the newest frame, so a slow consumer never
    gets an old buffered frame: frames it was too slow for are counted in ``dropped`` and show as
    gaps in ``Frame.index`` (the grab counter). Failed reads and frames of the wrong size are
    counted in ``skipped`` and logged; after ``max_failures`` failed reads in a row the stream
    ends (a video file ends at its last frame).
    """

    def __init__(
        self,
        device: int | str,
        *,
        width: int,
        height: int,
        fps: float,
        exposure: float | None = None,
        backend: int = cv2.CAP_ANY,
        max_failures: int = 30,
        timeout: float = 5.0,
    ) -> None:
        self.device = device
        self.width = int(width)
        self.height = int(height)
        self.fps = float(fps)
        self.timeout = float(timeout)
        self.max_failures = int(max_failures)
        self.frames = 0
        self.skipped = 0
        self.dropped = 0
        self.grabbed = 0
        cap = cv2.VideoCapture(device, backend)
        if not cap.isOpened():
            raise FrameError(f"camera {device!r}: cannot open")
        self._cap = cap
        # A video file (used to test this class) ends at its first failed read.
        self._is_file = isinstance(device, (str, Path)) and Path(device).is_file()
        cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.width)
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.height)
        cap.set(cv2.CAP_PROP_FPS, self.fps)
        self.exposure_manual = False
        if exposure is not None:
            self.exposure_manual = self._manual_exposure(float(exposure))
        self._cond = threading.Condition()
        self._latest: Frame | None = None
        self._running = True
        self._done = False
        self._thread = threading.Thread(target=self._grab_loop, name="camera-grabber", daemon=True)
        self._thread.start()

    def _manual_exposure(self, exposure: float) -> bool:
        cap = self._cap
        # Backends disagree on the "manual" value: V4L2 wants 1, DirectShow/MSMF 0.25.
        took = cap.set(cv2.CAP_PROP_AUTO_EXPOSURE, 1) or cap.set(cv2.CAP_PROP_AUTO_EXPOSURE, 0.25)
        took = cap.set(cv2.CAP_PROP_EXPOSURE, exposure) and took
        if not took:
            log.warning(
                "camera %r: backend %s does not take manual exposure; auto exposure stays on",
                self.device, cap.getBackendName(),
            )  # fmt: skip
        return bool(took)

    def __enter__(self) -> LiveCameraSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _grab_loop(self) -> None:
        failures = 0
        cap = self._cap
        while self._running:
            ok = cap.grab()
            stamp = time.monotonic()
            image = None
            if ok:
                ok, image = cap.retrieve()
            if not ok and self._is_file:
                log.info("camera %r: end of file after %d frames", self.device, self.grabbed)
                break
            if not ok:
                failures += 1
                self.skipped += 1
                if failures == 1 or failures % 10 == 0:
                    log.warning("camera %r: read failed (%d in a row)", self.device, failures)
                if failures >= self.max_failures:
                    log.warning("camera %r: %d failed reads, stream ends", self.device, failures)
                    break
                continue
            failures = 0
            index = self.grabbed
            if image is not None and image.ndim == 3 and image.shape[2] == 3:
                image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
            try:
                image = validate_frame(image, self.width, self.height)
            except FrameError as e:
                self.skipped += 1
                self.grabbed = index + 1
                if self.skipped <= 3 or self.skipped % 100 == 0:
                    log.warning("camera %r: frame %d skipped: %s", self.device, index, e)
                continue
            with self._cond:
                if self._latest is not None:
                    self.dropped += 1
                self._latest = Frame(index, stamp, image)
                # counted once stored: `grabbed - 1` is never newer than what read() hands out
                self.grabbed = index + 1
                self._cond.notify_all()
        with self._cond:
            self._done = True
            self._cond.notify_all()

    def read(self, timeout: float | None = None) -> Frame | None:
        """The newest frame not yet handed out, waiting up to ``timeout`` s (default: the
        source's timeout); None when the stream has ended or nothing came in time."""
        deadline = time.monotonic() + (self.timeout if timeout is None else timeout)
        with self._cond:
            while self._latest is None and not self._done:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                self._cond.wait(remaining)
            frame, self._latest = self._latest, None
        if frame is not None:
            self.frames += 1
        return frame

    def __iter__(self) -> Iterator[Frame]:
        while True:
            frame = self.read()
            if frame is None:
                if not self._done:
                    log.warning(
                        "camera %r: no frame for %.1f s, stream ends", self.device, self.timeout
                    )
                return
            yield frame

    @property
    def ended(self) -> bool:
        """The stream has ended (a video file at its end, or too many failed reads)."""
        return self._done

    def stats(self) -> dict[str, Any]:
        """Counters for the run's summary."""
        return {
            "source": str(self.device),
            "frames": self.frames,
            "dropped": self.dropped,
            "skipped": self.skipped,
            "reconnects": 0,
            "stamps": "host",
        }

    def close(self) -> None:
        self._running = False
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        if self._cap is not None and not self._thread.is_alive():
            self._cap.release()
            self._cap = None


# -------------------------------------------------------------------------------- any source

V4L2_EXPOSURE_UNIT_US = 100.0  # V4L2's exposure_time_absolute counts 100 us steps
# the [camera] keys an OpenCV (UVC) camera honours, and the one value it can do (None: any)
OPENCV_HONOURS: dict[str, object] = {
    "exposure_us": None,
    "frame_rate": None,
    "pixel_format": "Mono8",
    "trigger": "free",
    "stamps": "host",
}


def source_kind(spec: str | Path) -> str:
    """``"opencv"`` (``camera:N``, ``/dev/videoN``), ``"pylon"`` (``pylon:N`` / ``pylon:SERIAL``)
    or ``"recording"`` (anything else)."""
    s = str(spec)
    if s.startswith("camera:") or s.startswith("/dev/video"):
        return "opencv"
    if s.startswith("pylon:"):
        return "pylon"
    return "recording"


def open_source(
    spec: str | Path,
    *,
    width: int | None = None,
    height: int | None = None,
    fps: float = 30.0,
    settings: Any = None,
    exposure: float | None = None,
    queue: int = 1,
    max_slip: float | None = None,
) -> Any:
    """The FrameSource a spec names (:func:`source_kind`), asked for ``settings`` (a
    ``tracker.camera_settings.CameraSettings``; None: none). A key the source cannot honour
    raises CameraError naming the key and the source:

    - OpenCV (UVC): ``exposure_us`` (manual exposure; V4L2 in 100 us steps), ``frame_rate``,
      ``pixel_format = "Mono8"``, ``trigger = "free"``, ``stamps = "host"``; needs width and
      height; ``exposure`` is the older key in the backend's own units;
    - pylon: every key (:class:`tracker.pylon_source.PylonSource`), ``queue`` frames kept,
      ``max_slip`` as there;
    - recording: none (its frames are what they were).
    """
    from tracker.camera_settings import CameraSettings, refuse

    settings = settings or CameraSettings()
    s = str(spec)
    kind = source_kind(s)
    if kind == "pylon":
        from tracker.pylon_source import PylonSource

        extra = {} if max_slip is None else {"max_slip": max_slip}
        return PylonSource(s, settings=settings, width=width, height=height, queue=queue, **extra)
    if kind == "opencv":
        refuse(settings, s, "OpenCV (UVC)", OPENCV_HONOURS)
        if width is None or height is None:
            raise FrameError(f"{s}: a live camera needs width and height")
        device: int | str = int(s.split(":", 1)[1]) if s.startswith("camera:") else s
        if settings.exposure_us is not None:
            exposure = settings.exposure_us / V4L2_EXPOSURE_UNIT_US
        rate = settings.frame_rate or fps
        return LiveCameraSource(device, width=width, height=height, fps=rate, exposure=exposure)
    refuse(settings, s, "recording", {})
    return RecordingSource(s, width=width, height=height)

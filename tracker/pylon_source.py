"""A Basler camera through the vendor SDK (``pypylon``): ``pylon:N`` (N-th device the SDK
enumerates) or ``pylon:SERIAL`` (docs/lab.md, "The camera").

The SDK is imported when a source opens (``tracker`` imports without it). ``PYLON_CAMEMU=K``
makes the SDK present K emulated cameras (serials ``0815-0000`` ...), which the tests use; with
``emulator_images`` one serves a folder's image files in name order, pixel for pixel (PNGs from
uncompressed BMP copies, which it reads fast enough to keep its rate).

On open the source applies the :class:`~tracker.camera_settings.CameraSettings` given (ROI first,
then pixel format, trigger, frame rate, exposure, gain), each read back from the device into
``applied`` (a value the device rounds is reported as set); a value out of the device's range,
or a key the device cannot do, raises CameraError naming the key, the value, the range and the
source. Then a grabber thread retrieves frames:

- frame numbers from the camera's ``BlockID`` counter (:class:`FrameCounter`: a gap is a dropped
  frame, counted in ``dropped``);
- stamps: ``stamps = "camera"`` (the default) maps the camera's ``TimeStamp`` ticks onto
  ``time.monotonic()`` by :class:`ClockFit` (its residual in ``clock.residual``); a camera whose
  clock does not run (the emulator's stamps stay 0) is said once in the log and stamped from its
  frame counter instead (the emulator: counter x the set frame period from the host's time of
  its first frame, re-anchored when ``max_slip`` s off the host's clock, counted in ``slips``;
  another free-running camera: the counter fitted to the arrivals; a triggered one: arrival
  times); ``"host"`` stamps each frame with ``time.monotonic()`` when it arrives;
- ``queue`` frames are kept for the consumer (1: only the newest, as a tracker wants; frames
  replaced before they were read are counted in ``replaced``; they also leave gaps);
- a device that goes away (the SDK says it was removed, a retrieve fails, the grab stops, or no
  frame for ``timeout`` s while free-running) is destroyed and reopened with back-off
  (``backoff`` s doubling to ``max_backoff``), forever until :meth:`close`; ``reconnects``
  counts the reopenings and ``longest_gap`` the longest time without a frame (s). Nothing in
  that path raises to the consumer: :meth:`read` just returns None while no frame comes.
"""

from __future__ import annotations

import logging
import os
import shutil
import tempfile
import threading
import time
from collections import deque
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from tracker.camera_settings import CameraError, CameraSettings, ClockFit, FrameCounter
from tracker.frames import IMAGE_SUFFIXES, Frame, validate_frame

log = logging.getLogger(__name__)

EMULATOR_CLASS = "BaslerCamEmu"
# s the emulator's counter stamps may run off the host's clock before they are re-anchored (the
# planner's stale-pose rule allows 0.25 s); math.inf where no planner looks (replay, expose)
EMULATOR_SLIP = 0.1
_BLOCK_ID_BITS = {"BaslerGigE": 16}  # GigE Vision block ids wrap at 16 bits; USB3 at 64


def sdk() -> Any:
    """The ``pypylon.pylon`` module; CameraError when the SDK is not installed."""
    try:
        from pypylon import pylon
    except ImportError as e:  # pragma: no cover - pypylon is a test dependency
        raise CameraError(f"pylon camera: the pypylon package is not installed ({e})") from None
    return pylon


def list_devices() -> list[dict[str, str]]:
    """Every device the SDK sees: spec (``pylon:SERIAL``), index, serial, model, class, name."""
    pylon = sdk()
    out = []
    for k, d in enumerate(pylon.TlFactory.GetInstance().EnumerateDevices()):
        out.append(
            {
                "spec": f"pylon:{d.GetSerialNumber()}",
                "index": str(k),
                "serial": d.GetSerialNumber(),
                "model": d.GetModelName(),
                "class": d.GetDeviceClass(),
                "name": d.GetFriendlyName(),
            }
        )
    return out


def _device_info(spec: str) -> Any:
    """The SDK's DeviceInfo for ``pylon:N`` / ``pylon:SERIAL``; CameraError when absent."""
    pylon = sdk()
    key = spec.split(":", 1)[1]
    devices = list(pylon.TlFactory.GetInstance().EnumerateDevices())
    for d in devices:
        if d.GetSerialNumber() == key:
            return d
    if key.isdigit() and int(key) < len(devices):
        return devices[int(key)]
    seen = ", ".join(d.GetSerialNumber() for d in devices) or "none"
    raise CameraError(f"{spec}: no such pylon camera (devices: {seen})")


def _staged_images(folder: Path) -> Path:
    """A folder the emulator serves ``folder``'s image files from, in name order: uncompressed
    BMP copies of its PNG files (lossless; the emulator decodes a 1280x1024 PNG too slowly to
    keep 30 fps on a loaded 2-core host) and links to its JPEG files; nothing else (a
    recording's frames.csv would be a failed frame)."""
    import cv2

    files = sorted(
        p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES
    )
    if not files:
        raise CameraError(f"camera setting emulator_images: {folder}: no PNG/JPEG images")
    stage = Path(tempfile.mkdtemp(prefix="swarmstage-camemu-"))
    for p in files:
        if p.suffix.lower() == ".png":
            image = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
            if image is None or not cv2.imwrite(str(stage / f"{p.stem}.bmp"), image):
                raise CameraError(f"camera setting emulator_images: {p}: not a readable image")
        else:
            os.symlink(p.resolve(), stage / p.name)
    return stage


def _image_size(folder: Path) -> tuple[int, int]:
    """(height, width) of the first image file in ``folder``."""
    import cv2

    first = next(p for p in sorted(folder.iterdir()) if p.suffix.lower() in IMAGE_SUFFIXES)
    image = cv2.imread(str(first), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise CameraError(f"camera setting emulator_images: {first} is not a readable image")
    return int(image.shape[0]), int(image.shape[1])


class PylonSource:
    """Frames of a Basler camera (module docstring). ``width``/``height``: px every frame must
    have (the calibration's; None: the device's after the ROI); ``max_slip``: s the emulator's
    counter stamps may run off the host's clock before they start again from it (every slip is
    a jump in the stamps; ``math.inf``: never, where nothing compares them with the host's
    clock). Usable as a context manager."""

    kind = "pylon"

    def __init__(
        self,
        spec: str,
        *,
        settings: CameraSettings | None = None,
        width: int | None = None,
        height: int | None = None,
        queue: int = 1,
        timeout: float | None = None,
        backoff: float = 0.1,
        max_backoff: float = 2.0,
        max_slip: float = EMULATOR_SLIP,
    ) -> None:
        self.spec = str(spec)
        self.settings = settings or CameraSettings()
        self.width = width
        self.height = height
        self.queue = max(1, int(queue))
        self.backoff = float(backoff)
        self.max_backoff = float(max_backoff)
        self.max_slip = float(max_slip)
        self.frames = 0  # handed out
        self.skipped = 0  # failed grabs and bad frames
        self.replaced = 0  # newest-only: frames replaced before the consumer read them
        self.reconnects = 0
        self.slips = 0  # emulator only: stamps re-anchored to the host (it fell behind its rate)
        self.open_failures = 0
        self.longest_gap = 0.0
        self.arrivals: deque[tuple[int, float]] = deque(maxlen=1000)  # (number, host s)
        self.resumed_at: list[int] = []  # the number of the first frame after each reconnect
        self._resumed = False
        self.applied: dict[str, Any] = {}
        self.info: dict[str, str] = {}
        self.stamp_source = "host"
        self.clock = ClockFit()
        self.counter = FrameCounter()
        self._cond = threading.Condition()
        self._frames: deque[Frame] = deque()
        self._running = True
        self._cam: Any = None
        self._stages: dict[Path, Path] = {}  # emulator folders -> their staged links
        self.serving: Path | None = None
        self._last_host: float | None = None
        self._clock_checked = False
        self._first_tick: int | None = None
        self._said_no_clock = False
        self._anchor: float | None = None
        self._last_stamp: float | None = None
        self._lost_at: float | None = None
        self._opened_at = 0.0
        self._pad: tuple[int, int, int, int] | None = None
        self._grab_lock = threading.Lock()
        self._open()  # raises CameraError: no such device, a setting it cannot take
        self.frame_period = 1.0 / float(self.applied.get("frame_rate") or self._rate() or 30.0)
        self.timeout = float(timeout) if timeout is not None else max(1.0, 10 * self.frame_period)
        self._thread = threading.Thread(target=self._loop, name="pylon-grabber", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ device
    @property
    def is_emulator(self) -> bool:
        return self.info.get("class") == EMULATOR_CLASS

    @property
    def camera(self) -> Any:
        """The SDK's InstantCamera (None while the device is lost)."""
        return self._cam

    @property
    def dropped(self) -> int:
        """Frames the camera's counter skipped (the host missed them)."""
        return self.counter.dropped

    def _rate(self) -> float | None:
        cam = self._cam
        for name in ("ResultingFrameRate", "ResultingFrameRateAbs"):
            try:
                return float(getattr(cam, name).Value)
            except Exception:  # noqa: BLE001 - the feature differs between camera families
                continue
        return None

    def _open(self) -> None:
        pylon = sdk()
        info = _device_info(self.spec)
        cam = pylon.InstantCamera(pylon.TlFactory.GetInstance().CreateDevice(info))
        try:
            cam.Open()
        except Exception as e:
            cam.DestroyDevice()
            raise CameraError(f"{self.spec}: cannot open the camera: {e}") from None
        self._cam = cam
        self._opened_at = time.monotonic()
        self.info = {
            "serial": info.GetSerialNumber(),
            "model": info.GetModelName(),
            "class": info.GetDeviceClass(),
            "name": info.GetFriendlyName(),
        }
        self.counter.modulus = 1 << _BLOCK_ID_BITS.get(self.info["class"], 64)
        try:
            self._apply()
            cam.StartGrabbing(pylon.GrabStrategy_OneByOne)
        except BaseException:
            self._destroy()
            raise

    def _feature(self, *names: str) -> Any:
        cam = self._cam
        for n in names:
            try:
                node = getattr(cam, n)
                if node.IsWritable() or node.IsReadable():
                    return node
            except Exception:  # noqa: BLE001
                continue
        return None

    def _set(self, key: str, names: tuple[str, ...], value: Any) -> Any:
        """Set the first of ``names`` the device has to ``value``; return the read-back value."""
        node = self._feature(*names)
        if node is None or not node.IsWritable():
            raise CameraError(
                f"{self.spec}: camera setting {key}: the camera ({self.info.get('model')}) has "
                f"no writable {names[0]}"
            )
        try:
            node.Value = value
        except Exception as e:  # noqa: BLE001 - GenICam OutOfRange, InvalidArgument, ...
            rng = ""
            try:
                rng = f" (range {node.Min} .. {node.Max})"
            except Exception:  # noqa: BLE001 - an enumeration has no range
                try:
                    rng = f" (choices {', '.join(node.Symbolics)})"
                except Exception:  # noqa: BLE001
                    pass
            why = str(e).split(":")[0]
            raise CameraError(
                f"{self.spec}: camera setting {key} = {value!r} refused by the camera{rng}: {why}"
            ) from None
        return node.Value

    def _apply(self) -> None:
        s, cam = self.settings, self._cam
        applied: dict[str, Any] = {}
        if s.emulator_images is not None:
            if not self.is_emulator:
                raise CameraError(
                    f"{self.spec}: camera setting emulator_images: only the pylon camera "
                    f"emulator serves image files, this is a {self.info.get('model')}"
                )
            self._set("emulator_images", ("TestImageSelector",), "Off")
            self._set("emulator_images", ("ImageFileMode",), "On")
            exposure = s.exposure_us or float(
                self._feature("ExposureTime", "ExposureTimeAbs").Value
            )
            self._serve(self._emulator_folder(exposure))
            applied["emulator_images"] = s.emulator_images
            if s.roi is None:  # the emulated sensor is as large as the images it serves
                h, w = _image_size(self.serving)
                self._set("emulator_images", ("OffsetX",), 0)
                self._set("emulator_images", ("OffsetY",), 0)
                self._set("emulator_images", ("Width",), w)
                self._set("emulator_images", ("Height",), h)
        if s.roi is not None:
            x, y, w, h = s.roi
            # offsets to 0 first, so that any width/height the sensor has is accepted
            for key in ("OffsetX", "OffsetY"):
                self._set("roi", (key,), 0)
            aw = self._set("roi", ("Width",), w)
            ah = self._set("roi", ("Height",), h)
            ax = self._set("roi", ("OffsetX",), x)
            ay = self._set("roi", ("OffsetY",), y)
            applied["roi"] = (int(ax), int(ay), int(aw), int(ah))
        if s.pixel_format is not None:
            applied["pixel_format"] = self._set("pixel_format", ("PixelFormat",), s.pixel_format)
        if s.trigger is not None:
            self._set("trigger", ("TriggerSelector",), "FrameStart")
            if s.trigger == "line1":
                self._set("trigger", ("TriggerSource",), "Line1")
                self._set("trigger", ("TriggerMode",), "On")
            else:
                self._set("trigger", ("TriggerMode",), "Off")
            applied["trigger"] = s.trigger
        if s.frame_rate is not None:
            enable = self._feature("AcquisitionFrameRateEnable")
            if enable is not None and enable.IsWritable():
                enable.Value = True
            applied["frame_rate"] = float(
                self._set(
                    "frame_rate", ("AcquisitionFrameRate", "AcquisitionFrameRateAbs"), s.frame_rate
                )
            )
        if s.exposure_us is not None:
            auto = self._feature("ExposureAuto")
            if auto is not None and auto.IsWritable():
                auto.Value = "Off"
            applied["exposure_us"] = float(
                self._set("exposure_us", ("ExposureTime", "ExposureTimeAbs"), s.exposure_us)
            )
        if s.gain_db is not None:
            auto = self._feature("GainAuto")
            if auto is not None and auto.IsWritable():
                auto.Value = "Off"
            applied["gain_db"] = float(self._set("gain_db", ("Gain", "GainAbs"), s.gain_db))
        if s.stamps is not None:
            applied["stamps"] = s.stamps
        self.applied = applied
        self.stamp_source = "host" if s.stamps == "host" else "camera"
        self.counter_clock = ClockFit(nominal=1.0 / float(self._rate() or 30.0))
        w, h = int(cam.Width.Value), int(cam.Height.Value)
        self._pad = None
        if s.roi is not None and self.width is not None and self.height is not None:
            x, y = applied["roi"][:2]
            if (w, h) != (self.width, self.height) and x + w <= self.width and y + h <= self.height:
                # calibrated on the whole image: the window goes back to its place in it
                self._pad = (x, y, w, h)
                return
        if (self.width is not None and w != self.width) or (
            self.height is not None and h != self.height
        ):
            raise CameraError(
                f"{self.spec}: the camera delivers {w}x{h} px, the calibration is for "
                f"{self.width}x{self.height} (set [camera] roi, or calibrate this image size)"
            )
        self.width, self.height = w, h

    def _emulator_folder(self, exposure_us: float) -> Path:
        """The folder the emulator serves: emulator_images, or, when that holds folders named
        ``exposure_<N>us``, the one whose N is nearest ``exposure_us``."""
        base = Path(str(self.settings.emulator_images))
        banks = {}
        for p in base.iterdir():
            if p.is_dir() and p.name.startswith("exposure_") and p.name.endswith("us"):
                try:
                    banks[float(p.name[len("exposure_") : -2])] = p
                except ValueError:
                    continue
        if not banks:
            return base
        return banks[min(banks, key=lambda e: abs(e - exposure_us))]

    def _serve(self, folder: Path) -> None:
        if folder not in self._stages:
            self._stages[folder] = _staged_images(folder)
        self._set("emulator_images", ("ImageFilename",), str(self._stages[folder]))
        self.serving = folder

    def set_exposure(self, exposure_us: float) -> float:
        """Change the exposure while grabbing (the exposure assistant); returns the value the
        camera took (us). On the emulator with per-exposure image folders (docs/lab.md) the
        folder nearest the exposure is served from then on."""
        with self._grab_lock:
            value = float(
                self._set("exposure_us", ("ExposureTime", "ExposureTimeAbs"), exposure_us)
            )
            self.applied["exposure_us"] = value
            cam = self._cam
            if self.is_emulator and self.settings.emulator_images is not None:
                folder = self._emulator_folder(value)
                if folder != self.serving:  # the emulator takes a new folder between grabs
                    cam.StopGrabbing()
                    self._serve(folder)
                    cam.StartGrabbing(sdk().GrabStrategy_OneByOne)
        return value

    def feature_ranges(self) -> dict[str, dict[str, Any]]:
        """Value and range of the features the [camera] keys set (``camera probe``)."""
        out: dict[str, dict[str, Any]] = {}
        for names in (
            ("ExposureTime", "ExposureTimeAbs"),
            ("Gain", "GainAbs"),
            ("AcquisitionFrameRate", "AcquisitionFrameRateAbs"),
            ("Width",),
            ("Height",),
            ("OffsetX",),
            ("OffsetY",),
            ("PixelFormat",),
            ("TriggerMode",),
            ("TriggerSource",),
        ):
            node = self._feature(*names)
            if node is None:
                continue
            d: dict[str, Any] = {"value": node.Value}
            for attr in ("Min", "Max", "Inc", "Unit"):
                try:
                    d[attr.lower()] = getattr(node, attr)
                except Exception:  # noqa: BLE001
                    pass
            try:
                d["choices"] = list(node.Symbolics)
            except Exception:  # noqa: BLE001
                pass
            out[names[0]] = d
        return out

    def _destroy(self) -> None:
        cam, self._cam = self._cam, None
        if cam is None:
            return
        try:
            if cam.IsGrabbing():
                cam.StopGrabbing()
        except Exception:  # noqa: BLE001 - a removed device fails on everything
            pass
        try:
            cam.Close()
        except Exception:  # noqa: BLE001
            pass
        try:
            cam.DestroyDevice()
        except Exception:  # noqa: BLE001
            pass

    # ------------------------------------------------------------------ grabbing
    def _loop(self) -> None:
        pylon = sdk()
        while self._running:
            if self._cam is None:
                self._reopen()
                continue
            with self._grab_lock:  # set_exposure may restart the grab between two retrieves
                why = self._retrieve(pylon)
            if why is not None:
                self._lost(why)
        with self._cond:
            self._cond.notify_all()

    def _retrieve(self, pylon: Any) -> str | None:
        """Retrieve (up to 0.1 s) and keep one frame; the reason when the device is lost."""
        cam = self._cam
        try:
            result = cam.RetrieveResult(100, pylon.TimeoutHandling_Return)
        except Exception as e:  # noqa: BLE001 - the SDK raises on a vanished device
            return f"retrieve failed: {e}"
        now = time.monotonic()
        try:
            valid = result is not None and result.IsValid()
            if valid:
                self._take(result, now)
        finally:
            if result is not None and result.IsValid():
                result.Release()
        if not self._running:
            return None
        try:
            if cam.IsCameraDeviceRemoved():
                return "the SDK reports the device removed"
            if not valid and not cam.IsGrabbing():
                return "the grab stopped"
        except Exception as e:  # noqa: BLE001
            return f"device state unreadable: {e}"
        last = max(self._last_host or 0.0, self._opened_at)
        if self.settings.trigger != "line1" and now - last > self.timeout:
            return f"no frame for {now - last:.1f} s"
        return None

    def _take(self, result: Any, now: float) -> None:
        if not result.GrabSucceeded():
            self.skipped += 1
            if self.skipped <= 3 or self.skipped % 100 == 0:
                log.warning(
                    "%s: grab failed (%d so far): %s",
                    self.spec, self.skipped, result.GetErrorDescription(),
                )  # fmt: skip
            return
        raw = result.GetArray()
        if raw.dtype == np.uint16:
            image = (raw >> 4).astype(np.uint8) if self.settings.bits == 12 else None
        else:
            image = raw
        if self._pad is not None and image is not None:
            x, y, w, h = self._pad
            full = np.zeros((self.height, self.width), np.uint8)
            full[y : y + h, x : x + w] = image
            image = full
        try:
            image = validate_frame(image, self.width, self.height)
        except Exception as e:  # noqa: BLE001 - FrameError, counted
            self.skipped += 1
            if self.skipped <= 3 or self.skipped % 100 == 0:
                log.warning("%s: frame skipped: %s", self.spec, e)
            return
        if self._lost_at is not None:
            gap = now - self._lost_at
            self.longest_gap = max(self.longest_gap, gap)
            self.counter.reconnected(gap, self.frame_period)
            self._lost_at = None
            self._resumed = True
        elif self._last_host is not None:
            self.longest_gap = max(self.longest_gap, now - self._last_host)
        index = self.counter.number(int(result.BlockID))
        if self._resumed:
            self.resumed_at.append(index)
            self._resumed = False
        stamp = now
        if self.stamp_source == "camera":
            tick = int(result.TimeStamp)
            if not self._clock_checked:
                if self._first_tick is None:
                    self._first_tick = tick
                    self._anchor = now - index * self.frame_period
                else:
                    self._clock_checked = True
                    if tick == self._first_tick:
                        self._no_clock(tick)
            if self.stamp_source == "camera":
                stamp = self.clock.add(tick, now)
        if self.stamp_source == "counter":
            fitted = self.counter_clock.add(index, now)
            if self.is_emulator:
                # the emulator's counter at its set rate is the served recording's own clock
                # (its pacing on a loaded host is not); the fit is kept for the figures only
                if self._anchor is None:
                    self._anchor = now - index * self.frame_period
                stamp = self._anchor + index * self.frame_period
                if abs(now - stamp) > self.max_slip:
                    # the emulator fell behind (or ran ahead of) its rate by more than the
                    # planner's staleness allows: the stamps start again from the host's time
                    self.slips += 1
                    if self.slips == 1 or self.slips % 50 == 0:
                        log.warning(
                            "%s: the emulator is %.0f ms off its %g fps: stamps re-anchored to "
                            "the host's clock (%d times so far)",
                            self.spec, 1e3 * (now - stamp), 1 / self.frame_period, self.slips,
                        )  # fmt: skip
                    self._anchor = now - index * self.frame_period
                    stamp = now
            else:
                stamp = fitted
        if self._last_stamp is not None and stamp <= self._last_stamp:
            stamp = self._last_stamp + 1e-6  # a refit never sends a stamp back
        self._last_stamp = stamp
        self._last_host = now
        self.arrivals.append((index, now))
        frame = Frame(index, stamp, image)
        with self._cond:
            if len(self._frames) >= self.queue:
                self._frames.popleft()
                self.replaced += 1
            self._frames.append(frame)
            self._cond.notify_all()

    def _no_clock(self, tick: int) -> None:
        """The camera's stamps do not advance (the emulator's stay 0): said once. A
        free-running camera's frame counter is a clock too (one tick per frame period): its
        frames are stamped by the fit of the counter onto the host's arrival times; a
        triggered one gets the host's arrival stamps."""
        if self.settings.trigger == "line1":
            self.stamp_source = "host"
            how = "host stamps (arrival) instead"
        elif self.is_emulator:
            self.stamp_source = "counter"
            how = (
                "stamps from its frame counter at the set frame rate "
                f"({1 / self.frame_period:g} fps) from the host's time of the first frame"
            )
        else:
            self.stamp_source = "counter"
            how = "stamps from its frame counter fitted to the host's clock instead"
        if not self._said_no_clock:
            self._said_no_clock = True
            log.warning(
                "%s: the camera's clock does not run (frame stamps stay %d): %s",
                self.spec, tick, how,
            )  # fmt: skip

    def _lost(self, why: str) -> None:
        if self._lost_at is None:
            self._lost_at = self._last_host if self._last_host is not None else time.monotonic()
        log.warning("%s: camera lost (%s): reopening", self.spec, why)
        self._destroy()

    def _reopen(self) -> None:
        delay = self.backoff
        while self._running:
            try:
                self._open()
            except CameraError as e:
                self.open_failures += 1
                if self.open_failures <= 3 or self.open_failures % 20 == 0:
                    log.warning("%s: reopen failed (%s); again in %.1f s", self.spec, e, delay)
                end = time.monotonic() + delay
                while self._running and time.monotonic() < end:
                    time.sleep(0.02)
                delay = min(2 * delay, self.max_backoff)
                continue
            except Exception as e:  # noqa: BLE001 - never let the grabber die
                self.open_failures += 1
                log.warning("%s: reopen failed (%s)", self.spec, e)
                time.sleep(delay)
                delay = min(2 * delay, self.max_backoff)
                continue
            self.reconnects += 1
            self.clock.reset()
            self.counter_clock.reset()
            self._anchor = None
            self._clock_checked = False
            self._first_tick = None
            log.warning("%s: camera reopened (reconnect %d)", self.spec, self.reconnects)
            return

    # ------------------------------------------------------------------ consumer side
    @property
    def ended(self) -> bool:
        """A live camera's stream ends only when the source is closed."""
        return not self._running

    def read(self, timeout: float = 1.0) -> Frame | None:
        """The oldest frame kept (the newest with ``queue=1``), waiting up to ``timeout`` s;
        None when none came (the camera may be lost and being reopened) or the source closed."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while not self._frames and self._running:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(left)
            if not self._frames:
                return None
            frame = self._frames.popleft()
        self.frames += 1
        return frame

    def flush(self) -> int:
        """Forget the frames kept and not yet read; returns how many."""
        with self._cond:
            k = len(self._frames)
            self._frames.clear()
        return k

    def __iter__(self) -> Iterator[Frame]:
        while self._running:
            frame = self.read(0.2)
            if frame is not None:
                yield frame

    def _fit(self) -> ClockFit:
        return self.counter_clock if self.stamp_source == "counter" else self.clock

    def stats(self) -> dict[str, Any]:
        """Counters for the summary and ``camera probe``."""
        return {
            "source": self.spec,
            "frames": self.frames,
            "dropped": self.counter.dropped,
            "lost_in_outages": self.counter.lost,
            "replaced": self.replaced,
            "skipped": self.skipped,
            "reconnects": self.reconnects,
            "stamp_slips": self.slips,
            "longest_gap_s": round(self.longest_gap, 4),
            "stamps": self.stamp_source,
            "clock_residual_s": self._fit().residual if self._fit().points else None,
            "clock_ppm": self._fit().ppm if self._fit().points else None,
        }

    def __enter__(self) -> PylonSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._running = False
        with self._cond:
            self._cond.notify_all()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=3.0)
        self._destroy()
        for stage in self._stages.values():
            if stage.name.startswith("swarmstage-camemu-"):
                shutil.rmtree(stage, ignore_errors=True)
        self._stages.clear()

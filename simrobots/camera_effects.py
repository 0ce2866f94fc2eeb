"""What a lab camera does to the frames (docs/architecture.md section 14): the camera profile,
the realistic renderer and the calibration error.

:class:`CameraProfile` is one frozen set of camera-effect parameters. :func:`ideal` is the
perfect camera the simulator always had (sharp saturated spots on a flat background with white
noise, exact calibration); :func:`realistic` is what an overhead USB camera with an IR-pass filter
delivers in a lab:

- **LEDs**: a saturated core (the ideal spot, ``led_spot_radius_px`` at half intensity for a
  nominal LED) plus a wide **bloom** halo (lens scatter, ``bloom_fraction`` of the core exposure,
  Gaussian of ``bloom_sigma_px``) added in exposure before the sensor's saturating response
  ``255 (1 - exp(-E))``; every LED's brightness differs by up to ``led_brightness_spread``
  (uniform, fixed per LED, seeded) and falls off with the viewing angle theta from the camera
  as ``cos(theta) ** led_falloff_exponent`` (the LEDs radiate upwards).
- **Motion blur**: the exposure lasts ``exposure_s``, centred on the frame time; the robot moves
  and turns during it (``exposure_substeps`` sub-exposures along its motion), and a C LED that
  switches during the exposure shows partly lit.
- **Background**: a dark level plus an ambient IR gradient (light from a window on one side,
  ``ambient_window_grey`` more at that edge, a smooth ramp), a few static **hot spots**
  (reflections: LED-like dots, a glare patch, a streak), all under **vignetting** (brightness
  ``1 - vignetting_at_corner (rho / rho_corner) ** 2`` at distance rho from the principal point;
  it dims the LEDs too).
- **Noise**: read noise (``read_noise_grey``) and shot noise (variance
  ``shot_noise_grey2_per_grey`` times the signal in grey levels).
- **JPEG** at ``jpeg_quality`` (a USB camera in MJPEG mode), encoded and decoded with OpenCV.
- **Timing**: frame stamps jittered uniformly by +-``stamp_jitter_s``; now and then
  (``drop_burst_per_frame``) a burst of ``drop_burst_frames`` frames never arrives.
- **Calibration**: the camera that renders differs from the calibration the tracker is given by
  ``calibration_error_px`` RMS reprojection over the image (:func:`perturbed_camera`).

Rendering stays fast (the simulator renders 30 frames per simulated second): the background,
its noise and its JPEG artefacts come from a bank of pre-rendered frames (each 8-pixel band of a
frame from a random bank frame), and only the 8x8 JPEG blocks an LED touches are rendered and
compressed per frame. Baseline JPEG codes every 8x8 block of a grey image on its own (the DC
difference coding is lossless), so compressing those blocks as a mosaic gives them exactly the
artefacts they would have in the whole frame. The spots' exposure and the blocks' pixels are
numba kernels (:mod:`simrobots.render_kernels`); a caller that reuses frame buffers (the
simulator) passes ``out`` and lays the background ahead with :meth:`RealisticRenderer.prepare`
(docs/benchmarks.md, "Full loop at 200 robots").
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import cv2
import numpy as np

from simrobots import render_kernels as K
from tracker.camera_model import CameraLike, CameraModel


@dataclass(frozen=True)
class CameraProfile:
    """Camera-effect parameters of the simulated camera (module docstring). Grey levels are of
    the 8-bit frame; exposures are in units where 1 brings a pixel to 1 - 1/e of saturation."""

    name: str = "ideal"
    led_spot_radius_px: float = 2.5  # half-intensity radius of a nominal LED's core
    led_peak_exposure: float = 12.0  # exposure at the centre of a nominal LED's core
    led_brightness_spread: float = 0.0  # each LED x (1 + U(-spread, spread)), fixed per LED
    led_falloff_exponent: float = 0.0  # brightness x cos(viewing angle) ** exponent
    bloom_fraction: float = 0.0  # bloom peak exposure / core peak exposure
    bloom_sigma_px: float = 4.0  # bloom halo Gaussian sigma
    exposure_s: float = 0.0  # exposure time, centred on the frame time (0: instantaneous)
    exposure_substeps: int = 4  # sub-exposures for motion blur and blinking during exposure
    dark_level_grey: float = 8.0  # background level without ambient light
    ambient_window_grey: float = 0.0  # extra ambient IR at the window side of the image
    vignetting_at_corner: float = 0.0  # fractional brightness loss at the image corners
    hot_spots: int = 0  # static reflections in the background
    read_noise_grey: float = 2.0  # sensor read noise, standard deviation
    shot_noise_grey2_per_grey: float = 0.0  # shot-noise variance per grey level of signal
    noise_bank_frames: int = 0  # pre-rendered noisy frames served round (0: fresh noise)
    jpeg_quality: int = 0  # MJPEG quality 1..100 (0: lossless)
    stamp_jitter_s: float = 0.0  # frame stamps jittered uniformly by +- this
    drop_burst_per_frame: float = 0.0  # probability per frame that a burst of drops starts
    drop_burst_frames: int = 3  # frames lost in one burst
    calibration_error_px: float = 0.0  # RMS reprojection error of the tracker's calibration

    def __post_init__(self) -> None:
        checks = (
            (self.led_spot_radius_px > 0, "led_spot_radius_px must be > 0"),
            (self.led_peak_exposure > math.log(2.0), "led_peak_exposure must be > ln 2"),
            (0 <= self.led_brightness_spread < 1, "led_brightness_spread must be in [0, 1)"),
            (self.led_falloff_exponent >= 0, "led_falloff_exponent must be >= 0"),
            (self.bloom_fraction >= 0 and self.bloom_sigma_px > 0, "bad bloom"),
            (self.exposure_s >= 0 and self.exposure_substeps >= 1, "bad exposure"),
            (self.dark_level_grey >= 0 and self.ambient_window_grey >= 0, "bad background"),
            (0 <= self.vignetting_at_corner < 1, "vignetting_at_corner must be in [0, 1)"),
            (self.hot_spots >= 0 and self.noise_bank_frames >= 0, "counts must be >= 0"),
            (self.read_noise_grey >= 0 and self.shot_noise_grey2_per_grey >= 0, "bad noise"),
            (0 <= self.jpeg_quality <= 100, "jpeg_quality must be in 0..100"),
            (self.stamp_jitter_s >= 0, "stamp_jitter_s must be >= 0"),
            (0 <= self.drop_burst_per_frame <= 1, "drop_burst_per_frame must be in [0, 1]"),
            (self.drop_burst_frames >= 1, "drop_burst_frames must be >= 1"),
            (self.calibration_error_px >= 0, "calibration_error_px must be >= 0"),
        )
        for ok, message in checks:
            if not ok:
                raise ValueError(f"camera profile {self.name!r}: {message}")

    @property
    def is_ideal(self) -> bool:
        """True when no realistic effect is on: frames render exactly as the ideal camera's."""
        return (
            self.led_falloff_exponent == 0
            and self.bloom_fraction == 0
            and self.exposure_s == 0
            and self.ambient_window_grey == 0
            and self.vignetting_at_corner == 0
            and self.hot_spots == 0
            and self.shot_noise_grey2_per_grey == 0
            and self.jpeg_quality == 0
        )


def ideal() -> CameraProfile:
    """The perfect camera: sharp spots on a flat background, white noise, exact calibration,
    exact stamps (the frames the simulator has always rendered)."""
    return CameraProfile()


def realistic() -> CameraProfile:
    """A lab's overhead IR camera (module docstring): bloom, brightness spread, fall-off, motion
    blur over 8 ms, window light, vignetting, hot spots, shot and read noise, MJPEG at quality 80,
    +-3 ms stamps, bursts of 3 dropped frames about every 10 s, 1 px calibration error."""
    return CameraProfile(
        name="realistic",
        led_spot_radius_px=2.3,
        led_peak_exposure=20.0,
        led_brightness_spread=0.3,
        led_falloff_exponent=2.5,
        bloom_fraction=0.015,
        bloom_sigma_px=4.0,
        exposure_s=0.008,
        exposure_substeps=4,
        dark_level_grey=7.0,
        ambient_window_grey=50.0,
        vignetting_at_corner=0.35,
        hot_spots=5,
        read_noise_grey=1.8,
        shot_noise_grey2_per_grey=0.15,
        noise_bank_frames=8,
        jpeg_quality=80,
        stamp_jitter_s=0.003,
        drop_burst_per_frame=1.0 / 300.0,
        drop_burst_frames=3,
        calibration_error_px=1.0,
    )


PROFILES = {"ideal": ideal, "realistic": realistic}


def profile_named(name: str) -> CameraProfile:
    """The profile for ``--camera NAME`` (ideal | realistic); ValueError names the choices."""
    try:
        return PROFILES[name]()
    except KeyError:
        raise ValueError(
            f"unknown camera profile {name!r}: choose {' or '.join(PROFILES)}"
        ) from None


# ------------------------------------------------------------------------------ calibration error


def camera_like(model: CameraModel) -> SimpleNamespace:
    """A CameraLike (width, height, K, dist, homography) of a CameraModel."""
    return SimpleNamespace(
        width=model.width,
        height=model.height,
        K=model.K.copy(),
        dist=model.dist.copy(),
        homography=model.H.copy(),
    )


def reprojection_rms_px(a: CameraLike, b: CameraLike, *, samples: int = 25) -> float:
    """RMS pixel distance between where cameras ``a`` and ``b`` put the LED-plane points that
    ``a`` sees on a grid over its image (3 % margin): the reprojection error a calibration ``a``
    shows against the true camera ``b``."""
    ma, mb = CameraModel(a), CameraModel(b)
    gu = np.linspace(0.03, 0.97, samples) * (ma.width - 1)
    gv = np.linspace(0.03, 0.97, samples) * (ma.height - 1)
    uv = np.stack(np.meshgrid(gu, gv), axis=-1).reshape(-1, 2)
    err = mb.arena_to_pixels(ma.pixels_to_arena(uv)) - uv
    return float(np.sqrt(np.mean(np.sum(err * err, axis=1))))


def perturbed_camera(camera: CameraLike, *, seed: int, rms_px: float = 1.0) -> Any:
    """The camera as it really is when ``camera`` is its calibration with ``rms_px`` RMS
    reprojection error over the image: a seeded perturbation of the intrinsics (focal lengths,
    principal point), the distortion (k1, k2, p1, p2) and the homography (a shift, rotation,
    scale and tilt of the LED plane), scaled so that :func:`reprojection_rms_px` is ``rms_px``
    (to 1 %). Returns a copy of ``camera`` (``dataclasses.replace`` for a dataclass, else a
    namespace) with perturbed ``K``, ``dist`` and ``homography``."""
    if rms_px < 0:
        raise ValueError(f"rms_px must be >= 0, got {rms_px}")
    rng = np.random.default_rng([seed, 41])
    K0 = np.asarray(camera.K, np.float64).reshape(3, 3)
    d0 = np.asarray(camera.dist, np.float64).ravel()
    H0 = np.asarray(camera.homography, np.float64).reshape(3, 3)
    f = 0.5 * (K0[0, 0] + K0[1, 1])
    # unit perturbation: each term alone moves pixels by roughly a pixel at the image edge
    z = rng.standard_normal(12)
    half = 0.5 * max(int(camera.width), int(camera.height))
    dK = np.array([[z[0] * f / half, 0.0, z[2]], [0.0, z[1] * f / half, z[3]], [0.0, 0.0, 0.0]])
    dd = np.zeros_like(d0)
    r2 = (half / f) ** 2
    dd[:4] = [z[4] / (half * r2), z[5] / (half * r2 * r2), z[6] / (2 * half), z[7] / (2 * half)]
    # LED plane: shift (px), rotation and scale (1 px at the edge), tilt (1 px at the edge)
    c, s = math.cos(z[9] / half), math.sin(z[9] / half)
    sc = 1.0 + z[10] / half
    A = np.array([[sc * c, -sc * s, 0.0], [sc * s, sc * c, 0.0], [0.0, 0.0, 1.0]])
    scale_m = 1.0 / np.sqrt(abs(np.linalg.det(H0[:2, :2]) / H0[2, 2] ** 2))  # m per px
    tilt = z[11] / half / (half * scale_m)
    shift = z[8] * scale_m

    def build(alpha: float) -> Any:
        a = alpha
        T = np.array(
            [
                [1.0 + a * (A[0, 0] - 1), a * A[0, 1], a * shift],
                [a * A[1, 0], 1.0 + a * (A[1, 1] - 1), -a * shift],
                [a * tilt, -a * tilt, 1.0],
            ]
        )
        fields = {"K": K0 + a * dK, "dist": d0 + a * dd, "homography": H0 @ T}
        if dataclasses.is_dataclass(camera) and not isinstance(camera, type):
            return dataclasses.replace(camera, **fields)
        return SimpleNamespace(width=int(camera.width), height=int(camera.height), **fields)

    if rms_px == 0:
        return build(0.0)
    # the error grows about linearly with alpha: a few secant steps
    alpha, err = 1.0, reprojection_rms_px(camera, build(1.0))
    for _ in range(8):
        alpha *= rms_px / max(err, 1e-12)
        err = reprojection_rms_px(camera, build(alpha))
        if abs(err - rms_px) <= 0.01 * rms_px:
            break
    return build(alpha)


# ------------------------------------------------------------------------------ the renderer

JPEG_BLOCK = 8


def _jpeg(image: np.ndarray, quality: int) -> np.ndarray:
    ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("OpenCV could not JPEG-encode a frame")
    return cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)


class RealisticRenderer:
    """Renders realistic frames for one camera (module docstring).

    ``model``: the camera that renders (the true one, calibration error included); ``profile``;
    ``rng``: a generator for the static scene (gradient direction, hot spots); ``seed``: for the
    per-frame noise streams.
    """

    SPLIT_CYCLE = 90  # frames (3 s) between the renderer's trials of splitting (_split_choice)
    SPLIT_PROBE = 6  # frames drawn each way per trial

    def __init__(
        self, model: CameraModel, profile: CameraProfile, rng: np.random.Generator, seed: int
    ) -> None:
        self.model = model
        self.profile = p = profile
        self.width, self.height = model.width, model.height
        B = JPEG_BLOCK
        self.H8 = -(-self.height // B)
        self.W8 = -(-self.width // B)
        self.Hp, self.Wp = self.H8 * B, self.W8 * B  # padded to whole blocks
        # pixel coordinates as a row (1, Wp) and a column (Hp, 1), broadcast to the frame
        uu = np.minimum(np.arange(self.Wp, dtype=np.float32), self.width - 1)[None, :]
        vv = np.minimum(np.arange(self.Hp, dtype=np.float32), self.height - 1)[:, None]
        # (padding replicates the edge, as JPEG does)
        cx, cy = float(model.K[0, 2]), float(model.K[1, 2])
        corners = np.array([[0, 0], [self.width - 1, 0], [0, self.height - 1]], np.float64)
        corners = np.vstack([corners, [[self.width - 1, self.height - 1]]])
        self.rho_corner = float(np.max(np.hypot(corners[:, 0] - cx, corners[:, 1] - cy)))
        rho2 = ((uu - cx) ** 2 + (vv - cy) ** 2) / np.float32(self.rho_corner**2)
        self.vignette_map = (1.0 - p.vignetting_at_corner * rho2).astype(np.float32)
        # the window: a smooth ramp across the image from a random side
        ang = rng.uniform(-math.pi, math.pi)
        proj = (uu - 0.5 * self.width) * math.cos(ang) + (vv - 0.5 * self.height) * math.sin(ang)
        extent = 0.5 * (abs(self.width * math.cos(ang)) + abs(self.height * math.sin(ang)))
        ramp = np.clip(0.5 + 0.5 * proj / extent, 0.0, 1.0) ** 2
        scene = p.dark_level_grey + p.ambient_window_grey * ramp
        self.hot_spot_centres, hot = self._hot_spots(rng, uu, vv)
        scene = scene + hot
        self.ambient = np.clip(scene * self.vignette_map, 0.0, 255.0).astype(np.float32)
        self.window_angle = ang
        # per-frame streams
        self._bank_rng = np.random.default_rng([seed, 7])
        self._shot_rng = np.random.default_rng([seed, 8])
        frames = p.noise_bank_frames
        if frames > 0:  # fewer bank frames for large sensors (memory)
            frames = max(2, min(frames, round(frames * 1310720 / (self.Hp * self.Wp))))
        self.bank_frames = max(frames, 1)
        self._z = self._shot_rng.standard_normal(1 << 20, dtype=np.float32)  # shot-noise bank
        self._build_bank(fresh=p.noise_bank_frames == 0)
        self._prepared: list[tuple[np.ndarray, np.ndarray]] = []  # (frame buffer, bank rows)
        # id(buffer) -> (buffer, bank rows, spot blocks) of the last frame rendered into it
        self._kept: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        # frames touching this many blocks or more finish in two halves (the second on a
        # helper thread, :meth:`_finish`); more than any frame: one thread
        self.split_blocks = 1024
        self.split_frames = [0, 0]  # frames split: second half drawn here, by the helper
        self._split_count = 0  # frames that could split (_split_choice)
        self._split_times: tuple[list[float], list[float]] = ([], [])  # s: one, two halves
        self._split_on = True
        self._pool: ThreadPoolExecutor | None = None

    # ----------------------------------------------------------------------- static scene

    def _hot_spots(
        self, rng: np.random.Generator, uu: np.ndarray, vv: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(k, 2) pixel centres and the (Hp, Wp) grey levels of the static reflections: LED-like
        saturated dots, a glare patch, a streak, a faint spot (in that order, cycling)."""
        k = self.profile.hot_spots
        img = np.zeros((vv.shape[0], uu.shape[1]), np.float32)
        if k == 0:
            return np.zeros((0, 2)), img
        m = 0.08
        c = rng.uniform([m * self.width, m * self.height], [(1 - m) * self.width,
                        (1 - m) * self.height], (k, 2))  # fmt: skip
        kinds = [  # (sigma_u, sigma_v, peak exposure)
            (1.1, 1.1, 8.0),  # a tiny specular dot: looks like an LED
            (6.0, 6.0, 1.4),  # a glare patch
            (1.1, 1.1, 5.0),
            (14.0, 1.6, 2.0),  # a streak along an edge
            (3.0, 3.0, 0.5),  # faint
        ]
        for i in range(k):
            su, sv, peak = kinds[i % len(kinds)]
            rot = rng.uniform(0, math.pi)
            r = int(4 * max(su, sv)) + 2
            # the box |du|, |dv| <= r (coordinates are sorted: a range of rows and columns)
            cols = np.flatnonzero(np.abs(uu[0] - c[i, 0]) <= r)
            rows = np.flatnonzero(np.abs(vv[:, 0] - c[i, 1]) <= r)
            if cols.size == 0 or rows.size == 0:
                continue
            box = np.s_[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
            du = np.broadcast_to(uu[:, box[1]], (rows.size, cols.size)) - c[i, 0]
            dv = np.broadcast_to(vv[box[0], :], (rows.size, cols.size)) - c[i, 1]
            a = du * math.cos(rot) + dv * math.sin(rot)
            b = -du * math.sin(rot) + dv * math.cos(rot)
            e = peak * np.exp(-0.5 * ((a / su) ** 2 + (b / sv) ** 2))
            img[box] += (255.0 * -np.expm1(-e)).astype(np.float32)
        return c, img

    def _noisy(self, rng: np.random.Generator) -> np.ndarray:
        p = self.profile
        sigma = np.sqrt(p.read_noise_grey**2 + p.shot_noise_grey2_per_grey * self.ambient)
        img = rng.standard_normal(self.ambient.shape, dtype=np.float32)
        img *= sigma.astype(np.float32)
        img += self.ambient
        np.clip(img, 0.0, 255.0, out=img)
        img += np.float32(0.5)
        return img.astype(np.uint8)

    def _build_bank(self, fresh: bool) -> None:
        """The bank: noisy background frames before (``pre``, padded to whole blocks) and after
        (``post``, cropped to the image width: a frame's 8-row bands are contiguous) JPEG."""
        n = 1 if fresh else self.bank_frames
        self.fresh = fresh
        self.pre = np.empty((n, self.Hp, self.Wp), np.uint8)
        self.post = np.empty((n, self.Hp, self.width), np.uint8)
        for b in range(n):
            self._fill_bank(b)

    def _fill_bank(self, b: int) -> None:
        self.pre[b] = self._noisy(self._bank_rng)
        self.post[b] = self._compress(self.pre[b])[:, : self.width]

    def _compress(self, image: np.ndarray) -> np.ndarray:
        q = self.profile.jpeg_quality
        return _jpeg(image, q) if q > 0 else image.copy()

    # ----------------------------------------------------------------------- per frame

    def render(
        self,
        uv: np.ndarray,
        weight: np.ndarray,
        gain: np.ndarray,
        nominal: np.ndarray,
        bloom_uv: np.ndarray,
        bloom: np.ndarray,
        radius_px: np.ndarray | None = None,
        *,
        out: np.ndarray | None = None,
    ) -> np.ndarray:
        """One frame. Spots: ``uv`` (S, m, 2) sub-exposure centres (pixels) of m spots,
        ``weight`` (S, m) the fraction of the exposure each sub-exposure is lit (sums to the lit
        fraction), ``gain`` (m,) peak core exposure, ``nominal`` (m,) the exposure that sets
        the core's size (a dimmer LED makes a smaller saturated disc), ``radius_px`` (m,) the
        core's half-intensity radius at ``nominal`` (default the profile's
        ``led_spot_radius_px``); ``bloom_uv`` (m, 2), ``bloom`` (m,) the bloom's centre and
        peak exposure. Returns (H, W) uint8: ``out`` when given (a C-contiguous (H, W) uint8
        array the frame is written into), else a new array."""
        p = self.profile
        B = JPEG_BLOCK
        given = out is not None
        if out is None:
            out = np.empty((self.height, self.width), np.uint8)
        elif (
            out.shape != (self.height, self.width)
            or out.dtype != np.uint8
            or not out.flags.c_contiguous
        ):
            raise ValueError(
                f"out must be a C-contiguous ({self.height}, {self.width}) uint8 array"
            )
        rows = self._take_prepared(out)
        if rows is None:
            rows = self._bank_rng.integers(0, self.pre.shape[0], self.H8)
            if self.fresh:
                self._fill_bank(0)
            self._background(rows, out)
        m = gain.shape[0]
        ok = np.all(np.isfinite(uv), axis=(0, 2)) & np.all(np.isfinite(bloom_uv), axis=1)
        centre = np.where(ok[:, None], bloom_uv, 0.0)
        ok &= (centre[:, 0] > -30) & (centre[:, 0] < self.width + 30)
        ok &= (centre[:, 1] > -30) & (centre[:, 1] < self.height + 30)
        if m == 0 or not ok.any():
            if given:
                self._remember(out, rows, np.zeros(0, np.int64))
            return out
        if radius_px is None:
            radius_px = np.full(m, p.led_spot_radius_px)
        uv, weight, gain, nominal = uv[:, ok], weight[:, ok], gain[ok], nominal[ok]
        bloom_uv, bloom, radius_px = bloom_uv[ok], bloom[ok], np.asarray(radius_px)[ok]
        sigma = radius_px / np.sqrt(
            2.0 * np.log(np.maximum(nominal, 1.01 * math.log(2.0)) / math.log(2.0))
        )
        floor = 4e-3  # exposure below which a spot's tail is cut (~1 grey level)
        reach_core = float(np.max(sigma * np.sqrt(2 * np.log(np.maximum(gain, 1.0) / floor))))
        spread = float(np.max(np.abs(uv - bloom_uv[None])))
        Rc = int(math.ceil(reach_core + spread))
        top = float(bloom.max()) if p.bloom_fraction > 0 else 0.0
        sb = p.bloom_sigma_px
        Rb = int(math.ceil(sb * math.sqrt(2 * math.log(top / floor)))) if top > floor else 0
        base = np.rint(bloom_uv).astype(np.int64)  # (m, 2): every patch is centred here
        # the 8x8 blocks the spots touch, and each one's place in the exposure buffer
        mask = np.zeros(self.H8 * self.W8, bool)
        K.mark_blocks(base, max(Rc, Rb), self.width, self.height, self.W8, mask)
        blocks = np.flatnonzero(mask)
        nb = blocks.size
        slot = np.full(self.H8 * self.W8, -1, np.int64)
        slot[blocks] = np.arange(nb, dtype=np.int64) * (B * B)
        # exposures of the core over the sub-exposures and of the bloom; overlapping spots add
        E = np.zeros(nb * B * B)
        peak = np.ascontiguousarray(weight * gain[None, :], np.float64)
        K.expose_spots(E, slot, self.W8, self.width, self.height, base,
                       np.ascontiguousarray(uv, np.float64), peak, sigma.astype(np.float64),
                       Rc, np.ascontiguousarray(bloom_uv, np.float64),
                       bloom.astype(np.float64) if Rb > 0 else np.zeros(bloom.shape[0]),
                       float(sb), Rb)  # fmt: skip
        # the sensor's response and shot noise, the background under it, JPEG of those blocks
        # (a mosaic), into the frame
        z = self._shot_slice(E.size) if p.shot_noise_grey2_per_grey > 0 else None
        cols = min(nb, 64)
        mosaic = np.zeros((-(-nb // cols) * B, cols * B), np.uint8)
        # two halves of the blocks (whole mosaic rows), the second offered to a helper thread:
        # every step is per pixel or per block (JPEG too), and numpy, the kernels and OpenCV
        # release the GIL, so the frame is the same and the work takes both cores. A helper
        # that has not started when the first half is done (a loaded machine: no core free)
        # leaves the second half to this thread, which never waits for a thread to be
        # scheduled.
        half = (nb // 2) // cols * cols if nb >= self.split_blocks else 0
        split = half > 0 and self._split_choice()
        t0 = time.perf_counter()
        if split:
            claim = threading.Lock()  # taken by whoever draws the second half

            def second() -> bool:
                if not claim.acquire(blocking=False):
                    return False
                self._finish(E, z, blocks, rows, cols, mosaic, half, nb, out)
                return True

            other = self._helper().submit(second)
            self._finish(E, z, blocks, rows, cols, mosaic, 0, half, out)
            if claim.acquire(blocking=False):
                self._finish(E, z, blocks, rows, cols, mosaic, half, nb, out)
                self.split_frames[0] += 1
            else:
                other.result()  # the helper draws it: wait for it
                self.split_frames[1] += 1
        else:
            self._finish(E, z, blocks, rows, cols, mosaic, 0, nb, out)
        if half > 0:
            self._split_times[split].append(time.perf_counter() - t0)
        if given:
            self._remember(out, rows, blocks)
        return out

    def _finish(
        self,
        E: np.ndarray,
        z: np.ndarray | None,
        blocks: np.ndarray,
        rows: np.ndarray,
        cols: int,
        mosaic: np.ndarray,
        i0: int,
        i1: int,
        out: np.ndarray,
    ) -> None:
        """Blocks ``i0`` to ``i1`` of ``blocks`` (``i0`` a multiple of ``cols``): the sensor's
        response to their exposure ``E`` and its shot noise (``z`` the normals; None: no shot
        noise), the background under it, into their tiles of ``mosaic``, JPEG of those tiles,
        into ``out``."""
        p = self.profile
        B = JPEG_BLOCK
        q0, q1 = i0 * B * B, i1 * B * B
        signal = np.float32(255.0) * -np.expm1(-E[q0:q1].astype(np.float32))
        if z is not None:
            noise = np.sqrt(np.float32(p.shot_noise_grey2_per_grey) * signal) * z[q0:q1]
        else:
            noise = np.zeros(0, np.float32)
        tiles = mosaic[(i0 // cols) * B : -(-i1 // cols) * B]
        part = blocks[i0:i1]
        K.sensor_blocks(signal, noise, part, rows, self.pre, self.W8, cols, tiles)
        if p.jpeg_quality > 0:
            tiles = _jpeg(tiles, p.jpeg_quality)
        K.place_blocks(tiles, part, self.W8, cols, out)

    def _split_choice(self) -> bool:
        """Whether this frame's blocks are drawn in two halves. A split pays only when a core
        is free (on a machine busy with other jobs the helper thread waits to be scheduled
        and this thread for it), so the renderer tries both: of every ``SPLIT_CYCLE`` frames
        that could split, the first ``SPLIT_PROBE`` split, the next ``SPLIT_PROBE`` do not,
        and the rest go the way whose median wall time was the lower (the frame is the same
        either way)."""
        k = self._split_count % self.SPLIT_CYCLE
        self._split_count += 1
        if k == 0:
            self._split_times = ([], [])
        if k < 2 * self.SPLIT_PROBE:
            return k < self.SPLIT_PROBE
        if k == 2 * self.SPLIT_PROBE:
            one, two = self._split_times
            self._split_on = bool(one and two and np.median(two) < np.median(one))
        return self._split_on

    def _helper(self) -> ThreadPoolExecutor:
        if self._pool is None:
            self._pool = ThreadPoolExecutor(1, thread_name_prefix="render")
        return self._pool

    def prepare(self, out: np.ndarray, *, kept: bool = False) -> bool:
        """Draw the background of a coming frame into ``out`` (as :meth:`render`'s ``out``)
        ahead of time: the noise bands do not depend on the robots, so the simulator lays
        them while it waits for the planner, off the loop's critical path. The next
        :meth:`render` into ``out`` uses them (buffers are used in the order they were
        prepared, so the frames are the ones rendering without preparing gives). False, and
        nothing done, with fresh noise (no bank) or when ``out`` is prepared already.

        ``kept``: ``out`` still holds the frame this renderer last rendered into it, untouched
        since (the simulator's own buffers): only the bands whose bank frame changes are
        copied, and in the others only the blocks that frame's spots covered are restored
        (with a bank of two frames, half the bands stay). The result is the same."""
        if self.fresh or any(buf is out for buf, _ in self._prepared):
            return False
        if out.shape != (self.height, self.width) or not out.flags.c_contiguous:
            raise ValueError(f"out must be a C-contiguous ({self.height}, {self.width}) array")
        rows = self._bank_rng.integers(0, self.pre.shape[0], self.H8)
        last = self._kept.pop(id(out), None)
        if kept and last is not None and last[0] is out:
            self._update_background(rows, out, last[1], last[2])
        else:
            self._background(rows, out)
        self._prepared.append((out, rows))
        return True

    def _remember(self, out: np.ndarray, rows: np.ndarray, blocks: np.ndarray) -> None:
        """What the caller's buffer ``out`` now holds: the bank rows of its bands and the
        blocks the spots were drawn into (for :meth:`prepare` with ``kept``)."""
        self._kept.pop(id(out), None)
        self._kept[id(out)] = (out, rows, blocks)
        while len(self._kept) > 8:  # a few buffers in use at a time (the simulator's)
            del self._kept[next(iter(self._kept))]

    def _update_background(
        self, rows: np.ndarray, out: np.ndarray, old_rows: np.ndarray, old_blocks: np.ndarray
    ) -> None:
        """:meth:`_background` into a buffer that holds bands ``old_rows`` with spots on the
        blocks ``old_blocks``: the changed bands copied, the spots' blocks in the others
        restored."""
        B = JPEG_BLOCK
        bands = self.post.reshape(-1, B * self.width)
        full = self.height // B
        view = out[: full * B].reshape(full, B * self.width)
        changed = rows != old_rows
        K.copy_bands(bands, rows, changed[:full], self.H8, view)
        if full < self.H8 and changed[full]:
            out[full * B :] = self.post[rows[full], full * B : self.height]
        stale = old_blocks[~changed[old_blocks // self.W8]]
        K.restore_blocks(self.post, rows, stale, self.W8, out)

    def _take_prepared(self, out: np.ndarray) -> np.ndarray | None:
        for k, (buf, rows) in enumerate(self._prepared):
            if buf is out:
                del self._prepared[k]
                return rows
        return None

    def _background(self, rows: np.ndarray, out: np.ndarray) -> None:
        """out (H, W) <- 8-row band ``b`` of bank frame ``rows[b]`` after JPEG: one pass over
        the frame (contiguous bands, ``np.take``)."""
        B = JPEG_BLOCK
        full = self.height // B
        bands = self.post.reshape(-1, B * self.width)
        pick = rows * self.H8 + np.arange(self.H8)
        np.take(bands, pick[:full], axis=0, out=out[: full * B].reshape(full, B * self.width))
        if full < self.H8:
            out[full * B :] = self.post[rows[full], full * B : self.height]

    def _shot_slice(self, size: int) -> np.ndarray:
        """``size`` standard normals read circularly from a random start in the shot-noise
        bank (a view when they do not wrap)."""
        z = self._z
        start = int(self._shot_rng.integers(0, z.size))
        if start + size <= z.size:
            return z[start : start + size]
        if size <= z.size:
            return np.concatenate([z[start:], z[: size - (z.size - start)]])
        return np.resize(np.roll(z, -start), size)

    def _compress_blocks(self, blocks: np.ndarray) -> np.ndarray:
        """JPEG round trip of (nb, 8, 8) blocks as a mosaic (each block as in the full frame)."""
        if self.profile.jpeg_quality == 0:
            return blocks
        B = JPEG_BLOCK
        nb = blocks.shape[0]
        cols = min(nb, 64)
        rows = -(-nb // cols)
        tiles = np.zeros((rows * cols, B, B), np.uint8)
        tiles[:nb] = blocks
        mosaic = tiles.reshape(rows, cols, B, B).transpose(0, 2, 1, 3).reshape(rows * B, cols * B)
        out = _jpeg(np.ascontiguousarray(mosaic), self.profile.jpeg_quality)
        return out.reshape(rows, B, cols, B).transpose(0, 2, 1, 3).reshape(-1, B, B)[:nb]

"""Simulated overhead camera: renders the robots' IR LEDs from their true poses
(docs/architecture.md sections 5, 11).

Each robot carries three LEDs in its body frame (x forward, y left), millimetres: R = (-18, 0),
F = (+18, 0) always on, C = (-18, +15) showing its codeword. Robot i shows bit
``floor((t * (1 + drift[i]) + phase[i]) / bit_period) mod L`` of its code at time t, with
``phase[i]`` uniform in [0, L * bit_period) s and ``drift[i]`` uniform in [-drift_max, +drift_max]
(drawn from ``seed``; read them back as ``camera.phase`` / ``camera.drift``).

A frame is the LED plane seen through the calibrated camera (:class:`tracker.camera_model
.CameraModel`: homography then lens distortion). Each lit LED is a saturated spot: exposure
``E = gain * exp(-r^2 / (2 sigma^2))`` around the exact sub-pixel projection, sensor response
``255 * (1 - exp(-E))`` (smooth saturation), ``sigma`` chosen so the response is half way (127.5)
at ``led_spot_radius_px``. The response is evaluated at pixel centres on a small patch around each
spot (vectorised over all spots), so the intensity-weighted centroid of a noiseless spot lands on
the projected centre to ~0.01 px. Exposures of overlapping spots add. Then a constant
``background`` level, additive Gaussian sensor noise (``noise_sigma``, grey levels), rounding and
clipping to uint8.

Disturbances: :class:`Occlusion` (some LEDs of one robot hidden in a time window),
:class:`Reflection` (extra saturated blobs at arena positions, static or moving, in a time window;
also the way to render fixed reference LEDs for calibration), dropped frames (``drop_probability``
per frame, or the frame indices in ``drop_frames``): :meth:`SimCamera.render` returns None;
``led_gain_jitter`` varies the brightness of each LED by up to that fraction (seeded).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from tracker.camera_model import CameraModel
from tracker.frames import Frame

# LED positions in the body frame, metres, in the order R, F, C (docs/architecture.md section 5).
LED_BODY = np.array([[-0.018, 0.0], [0.018, 0.0], [-0.018, 0.015]], dtype=np.float64)
LED_R, LED_F, LED_C = 0, 1, 2
LED_NAMES = "RFC"


@dataclass(frozen=True)
class Occlusion:
    """Robot ``robot`` (fleet index) has the LEDs named in ``leds`` (subset of "RFC") hidden
    for ``t_start <= t < t_end`` (s)."""

    robot: int
    t_start: float
    t_end: float
    leds: str = "RFC"


@dataclass(frozen=True)
class Reflection:
    """A stray bright blob at arena position ``xy`` (m) at time ``t_start``, moving at
    ``velocity`` (m/s), visible for ``t_start <= t < t_end`` (s); with ``t_start = -inf`` it is
    static. ``radius_px`` None = the LED spot radius; ``gain`` scales the exposure (1 = as bright
    as an LED). Arena positions are in the LED plane (a reflection elsewhere appears wherever
    the camera sees it; give that place)."""

    xy: tuple[float, float]
    t_start: float = -math.inf
    t_end: float = math.inf
    velocity: tuple[float, float] = (0.0, 0.0)
    radius_px: float | None = None
    gain: float = 1.0

    def position(self, t: float) -> np.ndarray:
        dt = 0.0 if math.isinf(self.t_start) else t - self.t_start
        return np.asarray(self.xy, dtype=np.float64) + dt * np.asarray(self.velocity, np.float64)


def led_positions(poses: np.ndarray) -> np.ndarray:
    """(n, 3) poses [x, y, theta] (m, rad) -> (n, 3, 2) arena positions of LEDs R, F, C (m)."""
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    bx, by = LED_BODY[:, 0], LED_BODY[:, 1]
    x = poses[:, 0:1] + c[:, None] * bx - s[:, None] * by
    y = poses[:, 1:2] + s[:, None] * bx + c[:, None] * by
    return np.stack([x, y], axis=2)


class SimCamera:
    """Renders frames of the fleet (module docstring).

    ``camera_model``: the CameraModel (image size, K, dist, homography). ``fleet_codes``: (n, L)
    uint8 bit matrix in fleet order (``tracker.ledcode.codes_as_arrays``). ``bit_period``: s per
    bit. ``phase``/``drift`` override the seeded draws ((n,) s and (n,) fractions).
    """

    def __init__(
        self,
        camera_model: CameraModel,
        fleet_codes: np.ndarray,
        bit_period: float,
        *,
        seed: int = 0,
        led_spot_radius_px: float = 2.5,
        led_gain: float = 12.0,
        noise_sigma: float = 2.0,
        background: float = 8.0,
        drift_max: float = 0.01,
        phase: Sequence[float] | np.ndarray | None = None,
        drift: Sequence[float] | np.ndarray | None = None,
        occlusions: Iterable[Occlusion] = (),
        reflections: Iterable[Reflection] = (),
        drop_probability: float = 0.0,
        drop_frames: Iterable[int] = (),
        led_gain_jitter: float = 0.0,
        noise_bank: int = 0,
    ) -> None:
        codes = np.asarray(fleet_codes)
        if codes.ndim != 2 or (codes.size and not np.isin(codes, (0, 1)).all()):
            raise ValueError(f"fleet_codes must be an (n, L) array of 0/1, got shape {codes.shape}")
        if not bit_period > 0:
            raise ValueError(f"bit_period must be > 0 s, got {bit_period}")
        if not led_spot_radius_px > 0 or not led_gain > math.log(2):
            raise ValueError("led_spot_radius_px must be > 0 and led_gain > ln 2")
        if noise_sigma < 0 or not 0 <= drop_probability <= 1 or drift_max < 0:
            raise ValueError("noise_sigma, drift_max must be >= 0, drop_probability in [0, 1]")
        self.model = camera_model
        self.width, self.height = camera_model.width, camera_model.height
        self.codes = codes.astype(np.uint8)
        self.n, self.code_length = self.codes.shape
        self.bit_period = float(bit_period)
        self.led_spot_radius_px = float(led_spot_radius_px)
        self.led_gain = float(led_gain)
        self.noise_sigma = float(noise_sigma)
        self.background = float(background)
        rng = np.random.default_rng(seed)
        L = max(self.code_length, 1)
        drawn_phase = rng.uniform(0.0, L * self.bit_period, self.n)
        drawn_drift = rng.uniform(-drift_max, drift_max, self.n)
        self.phase = drawn_phase if phase is None else np.asarray(phase, np.float64).reshape(self.n)
        self.drift = drawn_drift if drift is None else np.asarray(drift, np.float64).reshape(self.n)
        if not 0 <= led_gain_jitter < 1:
            raise ValueError(f"led_gain_jitter must be in [0, 1), got {led_gain_jitter}")
        # (n, 3) exposure of each LED: LEDs and their angles to the camera differ
        self.led_gains = self.led_gain * (
            1.0 + led_gain_jitter * rng.uniform(-1.0, 1.0, (self.n, 3))
        )
        self.occlusions = tuple(occlusions)
        for o in self.occlusions:
            if not 0 <= o.robot < self.n or set(o.leds) - set(LED_NAMES):
                raise ValueError(f"bad occlusion {o}: robot index in [0, {self.n}), leds in 'RFC'")
        self.reflections = tuple(reflections)
        self.drop_probability = float(drop_probability)
        self.drop_frames = frozenset(int(i) for i in drop_frames)
        self._noise_rng = np.random.default_rng([seed, 1])
        # noise_bank > 0: draw that many noise frames once and serve each frame one of them,
        # circularly shifted by a random offset -- a ~10 ms normal draw of 1.3 Mpx per frame
        # becomes a ~1 ms copy (the simulator's loop; tests of the tracker use fresh noise)
        if noise_bank < 0:
            raise ValueError(f"noise_bank must be >= 0, got {noise_bank}")
        self.noise_bank = int(noise_bank)
        self._bank: np.ndarray | None = None
        self._drop_rng = np.random.default_rng([seed, 2])
        self.dropped = 0

    @classmethod
    def from_config(cls, camera: object, fleet: object, **options: object) -> SimCamera:
        """A SimCamera for a camera config (CameraConfig-like: width, height, K, dist,
        homography) and a fleet config (``bit_period`` and ``robots`` with ``.code``, e.g.
        ``swarmstage.config.FleetConfig``); ``options`` go to the constructor (seed, noise...)."""
        from tracker.ledcode import codes_as_arrays

        codes = codes_as_arrays([r.code for r in fleet.robots])  # type: ignore[attr-defined]
        model = CameraModel(camera)  # type: ignore[arg-type]
        return cls(model, codes, fleet.bit_period, **options)  # type: ignore[attr-defined,arg-type]

    # ------------------------------------------------------------------ truth for tests / sim

    def bit_index(self, t: float) -> np.ndarray:
        """(n,) int: the code bit each robot's C LED shows at time t (s)."""
        k = np.floor((t * (1.0 + self.drift) + self.phase) / self.bit_period)
        return np.mod(k, self.code_length).astype(np.int64)

    def led_on(self, t: float) -> np.ndarray:
        """(n, 3) bool: LEDs R, F, C lit at time t (before occlusions)."""
        on = np.ones((self.n, 3), dtype=bool)
        if self.n:
            on[:, LED_C] = self.codes[np.arange(self.n), self.bit_index(t)] == 1
        return on

    def _poses(self, poses: np.ndarray) -> np.ndarray:
        arr = np.asarray(poses, dtype=np.float64)
        if arr.shape != (self.n, 3):
            raise ValueError(f"poses must be ({self.n}, 3) [x, y, theta], got {arr.shape}")
        return arr

    def visible(self, poses: np.ndarray, t: float) -> np.ndarray:
        """(n, 3) bool: LEDs lit, not occluded, robot present (finite pose) at time t."""
        poses = self._poses(poses)
        vis = self.led_on(t) & np.all(np.isfinite(poses), axis=1)[:, None]
        for o in self.occlusions:
            if o.t_start <= t < o.t_end:
                for name in o.leds:
                    vis[o.robot, LED_NAMES.index(name)] = False
        return vis

    def spot_centres(self, poses: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact projected centres of the visible LED spots: (m, 2) pixels (u, v) and (m, 2)
        int [robot index, LED index 0=R 1=F 2=C], robots in fleet order. Reflections excluded."""
        poses = self._poses(poses)
        vis = self.visible(poses, t)
        robot, led = np.nonzero(vis)
        if robot.size == 0:
            return np.zeros((0, 2)), np.zeros((0, 2), dtype=np.int64)
        xy = led_positions(poses[robot])[np.arange(robot.size), led]
        return self.model.arena_to_pixels(xy), np.stack([robot, led], axis=1)

    def reflection_centres(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reflections active at t: (k, 2) pixel centres, (k,) radius px, (k,) gain."""
        active = [r for r in self.reflections if r.t_start <= t < r.t_end]
        if not active:
            return np.zeros((0, 2)), np.zeros(0), np.zeros(0)
        xy = np.stack([r.position(t) for r in active])
        radius = np.array([r.radius_px or self.led_spot_radius_px for r in active])
        gain = np.array([r.gain for r in active])
        return self.model.arena_to_pixels(xy), radius, gain

    # ------------------------------------------------------------------ rendering

    def is_dropped(self, index: int | None) -> bool:
        """Whether the frame with this index is dropped (draws from the drop generator)."""
        if index is not None and index in self.drop_frames:
            return True
        return self.drop_probability > 0 and self._drop_rng.random() < self.drop_probability

    def render(self, poses: np.ndarray, t: float, *, index: int | None = None) -> np.ndarray | None:
        """(H, W) uint8 frame of the robots at ``poses`` ((n, 3) m, rad, fleet order; a NaN row =
        robot absent) at time ``t`` (s); None when the frame is dropped (``index`` is the frame
        number checked against ``drop_frames``)."""
        if self.is_dropped(index):
            self.dropped += 1
            return None
        uv, ids = self.spot_centres(poses, t)
        ruv, rradius, rgain = self.reflection_centres(t)
        radius = np.concatenate([np.full(uv.shape[0], self.led_spot_radius_px), rradius])
        gain = np.concatenate([self.led_gains[ids[:, 0], ids[:, 1]], rgain * self.led_gain])
        # the spot size comes from the optics at the nominal LED brightness; a dimmer LED
        # (jitter) gives a smaller saturated disc, as on the real sensor
        nominal = np.concatenate([np.full(uv.shape[0], self.led_gain), rgain * self.led_gain])
        return self.render_spots(np.concatenate([uv, ruv]), radius, gain, nominal_gain=nominal)

    def capture(self, poses: np.ndarray, t: float, index: int) -> Frame | None:
        """:meth:`render` wrapped in a Frame (None when dropped)."""
        image = self.render(poses, t, index=index)
        return None if image is None else Frame(int(index), float(t), image)

    def render_spots(
        self,
        uv: np.ndarray,
        radius_px: np.ndarray | float,
        gain: np.ndarray | float,
        *,
        nominal_gain: np.ndarray | float | None = None,
    ) -> np.ndarray:
        """(H, W) uint8 frame with spots at the (m, 2) sub-pixel centres ``uv``, peak exposures
        ``gain`` (m,), plus background and noise. ``radius_px`` (m,) is the half-intensity radius
        a spot of exposure ``nominal_gain`` (default: ``gain``) would have."""
        H, W = self.height, self.width
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        m = uv.shape[0]
        radius = np.broadcast_to(np.asarray(radius_px, np.float64), (m,))
        gain = np.broadcast_to(np.asarray(gain, np.float64), (m,))
        nominal = gain if nominal_gain is None else np.asarray(nominal_gain, np.float64)
        nominal = np.broadcast_to(np.maximum(nominal, 1.01 * math.log(2.0)), (m,))
        if self.noise_sigma > 0 and self.noise_bank > 0:
            if self._bank is None:
                bank = self._noise_rng.standard_normal((self.noise_bank, H * W), np.float32)
                bank *= np.float32(self.noise_sigma)
                bank += np.float32(self.background)
                self._bank = bank
            k = int(self._noise_rng.integers(self.noise_bank))
            img = np.roll(self._bank[k], int(self._noise_rng.integers(H * W))).reshape(H, W)
        elif self.noise_sigma > 0:
            img = self._noise_rng.standard_normal((H, W), dtype=np.float32)
            img *= np.float32(self.noise_sigma)
            img += np.float32(self.background)
        else:
            img = np.full((H, W), self.background, dtype=np.float32)
        inside = (
            np.all(np.isfinite(uv), axis=1)
            & (uv[:, 0] > -4 * radius)
            & (uv[:, 0] < W + 4 * radius)
            & (uv[:, 1] > -4 * radius)
            & (uv[:, 1] < H + 4 * radius)
        )
        uv, radius, gain, nominal = uv[inside], radius[inside], gain[inside], nominal[inside]
        if uv.shape[0]:
            # sigma: response 255 (1 - exp(-E g)) is half way where E g = ln 2, at r = radius
            sigma = radius / np.sqrt(2.0 * np.log(nominal / math.log(2.0)))
            # patch reaching where the response is < 0.05 grey levels: gain g < 2e-4
            reach = sigma * np.sqrt(2.0 * np.log(np.maximum(gain, 1.0) / 2e-4))
            half = int(math.ceil(float(reach.max())))
            off = np.arange(-half, half + 1)
            base = np.rint(uv).astype(np.int64)  # (m, 2) nearest pixel
            pu = base[:, 0, None, None] + off[None, None, :]  # (m, 1, P) columns
            pv = base[:, 1, None, None] + off[None, :, None]  # (m, P, 1) rows
            du = pu - uv[:, 0, None, None]
            dv = pv - uv[:, 1, None, None]
            expo = gain[:, None, None] * np.exp(
                -(du * du + dv * dv) / (2.0 * sigma[:, None, None] ** 2)
            )
            pu, pv = np.broadcast_arrays(pu, pv)
            ok = (pu >= 0) & (pu < W) & (pv >= 0) & (pv < H)
            flat = (pv * W + pu)[ok]
            e = expo[ok]
            uniq, inv = np.unique(flat, return_inverse=True)
            total = np.bincount(inv, weights=e, minlength=uniq.size)
            img.ravel()[uniq] += (255.0 * -np.expm1(-total)).astype(np.float32)
        np.clip(img, 0.0, 255.0, out=img)
        img += np.float32(0.5)
        return img.astype(np.uint8)

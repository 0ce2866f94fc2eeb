"""Simulated overhead camera: renders the robots' IR LEDs from their true poses
(docs/architecture.md sections 5, 11, 14).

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

That is the *ideal* camera profile, the default. The *realistic* profile
(``SimCamera(..., profile=realistic())``, :mod:`simrobots.camera_effects`) renders what a lab's
overhead camera delivers: bloom, brightness spread and fall-off with viewing angle, motion blur
over the exposure, window light, vignetting, hot spots, shot and read noise, MJPEG, jittered
stamps (:meth:`SimCamera.capture`), bursts of dropped frames, and a rendering camera that differs
from the calibration ``model`` the tracker is given (``render_model``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from simrobots.camera_effects import (
    CameraProfile,
    RealisticRenderer,
    camera_like,
    ideal,
    perturbed_camera,
)
from tracker.camera_model import CameraModel, apply_homography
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

    ``camera_model``: the CameraModel (image size, K, dist, homography) -- the calibration the
    tracker is given. ``fleet_codes``: (n, L) uint8 bit matrix in fleet order
    (``tracker.ledcode.codes_as_arrays``). ``bit_period``: s per bit. ``phase``/``drift``
    override the seeded draws ((n,) s and (n,) fractions). ``profile``: the camera effects
    (:mod:`simrobots.camera_effects`; default the ideal camera). ``led_spot_radius_px``,
    ``led_gain`` (peak exposure), ``noise_sigma`` (read noise, grey levels), ``background``
    (dark level, grey levels), ``led_gain_jitter`` (brightness spread) and ``noise_bank`` (bank
    frames), when given, override the profile's values.

    Under a profile with a calibration error the frames are rendered by ``render_model``, a
    perturbed copy of ``camera_model`` (:func:`simrobots.camera_effects.perturbed_camera`);
    ``model`` stays the nominal calibration.
    """

    def __init__(
        self,
        camera_model: CameraModel,
        fleet_codes: np.ndarray,
        bit_period: float,
        *,
        profile: CameraProfile | None = None,
        seed: int = 0,
        led_spot_radius_px: float | None = None,
        led_gain: float | None = None,
        noise_sigma: float | None = None,
        background: float | None = None,
        drift_max: float = 0.01,
        phase: Sequence[float] | np.ndarray | None = None,
        drift: Sequence[float] | np.ndarray | None = None,
        occlusions: Iterable[Occlusion] = (),
        reflections: Iterable[Reflection] = (),
        drop_probability: float = 0.0,
        drop_frames: Iterable[int] = (),
        led_gain_jitter: float | None = None,
        noise_bank: int | None = None,
    ) -> None:
        codes = np.asarray(fleet_codes)
        if codes.ndim != 2 or (codes.size and not np.isin(codes, (0, 1)).all()):
            raise ValueError(f"fleet_codes must be an (n, L) array of 0/1, got shape {codes.shape}")
        if not bit_period > 0:
            raise ValueError(f"bit_period must be > 0 s, got {bit_period}")
        if noise_bank is not None and noise_bank < 0:
            raise ValueError(f"noise_bank must be >= 0, got {noise_bank}")
        if led_gain_jitter is not None and not 0 <= led_gain_jitter < 1:
            raise ValueError(f"led_gain_jitter must be in [0, 1), got {led_gain_jitter}")
        overrides = {
            "led_spot_radius_px": led_spot_radius_px,
            "led_peak_exposure": led_gain,
            "read_noise_grey": noise_sigma,
            "dark_level_grey": background,
            "led_brightness_spread": led_gain_jitter,
            "noise_bank_frames": noise_bank,
        }
        try:
            profile = dataclasses.replace(
                profile or ideal(), **{k: v for k, v in overrides.items() if v is not None}
            )
        except ValueError:
            raise ValueError(
                "led_spot_radius_px must be > 0 and led_gain > ln 2, noise_sigma >= 0"
            ) from None
        if not 0 <= drop_probability <= 1 or drift_max < 0:
            raise ValueError("noise_sigma, drift_max must be >= 0, drop_probability in [0, 1]")
        self.profile = profile
        self.model = camera_model
        self.width, self.height = camera_model.width, camera_model.height
        self.codes = codes.astype(np.uint8)
        self.n, self.code_length = self.codes.shape
        self.bit_period = float(bit_period)
        self.led_spot_radius_px = float(profile.led_spot_radius_px)
        self.led_gain = float(profile.led_peak_exposure)
        self.noise_sigma = float(profile.read_noise_grey)
        self.background = float(profile.dark_level_grey)
        rng = np.random.default_rng(seed)
        L = max(self.code_length, 1)
        drawn_phase = rng.uniform(0.0, L * self.bit_period, self.n)
        drawn_drift = rng.uniform(-drift_max, drift_max, self.n)
        self.phase = drawn_phase if phase is None else np.asarray(phase, np.float64).reshape(self.n)
        self.drift = drawn_drift if drift is None else np.asarray(drift, np.float64).reshape(self.n)
        # (n, 3) exposure of each LED: LEDs and their angles to the camera differ
        self.led_gains = self.led_gain * (
            1.0 + profile.led_brightness_spread * rng.uniform(-1.0, 1.0, (self.n, 3))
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
        self.noise_bank = int(profile.noise_bank_frames)
        self._bank: np.ndarray | None = None
        self._drop_rng = np.random.default_rng([seed, 2])
        self._burst_rng = np.random.default_rng([seed, 5])
        self._stamp_rng = np.random.default_rng([seed, 6])
        self._burst_left = 0
        self.dropped = 0
        # the camera as it really is (a calibration is never exact)
        if profile.calibration_error_px > 0:
            true = perturbed_camera(
                camera_like(camera_model), seed=seed, rms_px=profile.calibration_error_px
            )
            self.render_model = CameraModel(true)
        else:
            self.render_model = camera_model
        self._realistic: RealisticRenderer | None = None
        if not profile.is_ideal:
            self._realistic = RealisticRenderer(
                self.render_model, profile, np.random.default_rng([seed, 3]), seed
            )
        self._previous: tuple[float, np.ndarray] | None = None  # (t, poses) of the last render
        self.obstacles: tuple[np.ndarray, ...] = ()  # static obstacles, drawn dark
        self.intruders = None  # simrobots.intruders.Intruders, dark disks occluding the LEDs
        self._obstacle_pixels: np.ndarray | None = None  # flat pixel indices of the obstacles

    def set_scene(self, obstacles: Sequence[np.ndarray] = (), intruders=None) -> None:
        """What else is in the arena (docs/architecture.md section 13): static obstacles
        ((k, 2) m polygons, 2 points a wall) and intruders (simrobots.intruders.Intruders),
        drawn as dark shapes (grey 0) over every frame, hiding the LEDs they cover."""
        self.obstacles = tuple(np.asarray(p, np.float64).reshape(-1, 2) for p in obstacles)
        self.intruders = intruders
        self._obstacle_pixels = None

    def _paint_scene(self, img: np.ndarray, t: float) -> np.ndarray:
        import cv2

        if self.obstacles and self._obstacle_pixels is None:
            mask = np.zeros(img.shape, np.uint8)
            for poly in self.obstacles:
                ring = _densify(poly, closed=poly.shape[0] > 2)
                uv = self.render_model.arena_to_pixels(ring)
                pts = np.rint(uv[np.all(np.isfinite(uv), axis=1)]).astype(np.int32)
                if poly.shape[0] > 2:
                    cv2.fillPoly(mask, [pts], 1)
                else:
                    cv2.polylines(mask, [pts], False, 1, thickness=4)
            self._obstacle_pixels = np.flatnonzero(mask)
        if self._obstacle_pixels is not None and self._obstacle_pixels.size:
            img.ravel()[self._obstacle_pixels] = 0
        if self.intruders is not None and len(self.intruders):
            _, pos, _, radii = self.intruders.at(t)
            angle = np.linspace(0.0, 2.0 * np.pi, 48, endpoint=False)
            ring = np.column_stack([np.cos(angle), np.sin(angle)])
            for c, r in zip(pos, radii, strict=True):
                uv = self.render_model.arena_to_pixels(c + r * ring)
                pts = np.rint(uv[np.all(np.isfinite(uv), axis=1)]).astype(np.int32)
                if pts.shape[0] >= 3:
                    cv2.fillPoly(img, [pts], 0)
        return img

    @classmethod
    def from_config(cls, camera: object, fleet: object, **options: object) -> SimCamera:
        """A SimCamera for a camera config (CameraConfig-like: width, height, K, dist,
        homography) and a fleet config (``bit_period`` and ``robots`` with ``.code``, e.g.
        ``swarmstage.config.FleetConfig``); ``options`` go to the constructor (``profile``, seed,
        noise...)."""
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
        return self.led_on(t) & self.in_view(poses, t)

    def in_view(self, poses: np.ndarray, t: float) -> np.ndarray:
        """(n, 3) bool: LEDs not occluded on a present robot (finite pose) at time t."""
        poses = self._poses(poses)
        vis = np.repeat(np.all(np.isfinite(poses), axis=1)[:, None], 3, axis=1)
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
        return self.render_model.arena_to_pixels(xy), np.stack([robot, led], axis=1)

    def reflection_centres(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reflections active at t: (k, 2) pixel centres, (k,) radius px, (k,) gain."""
        active = [r for r in self.reflections if r.t_start <= t < r.t_end]
        if not active:
            return np.zeros((0, 2)), np.zeros(0), np.zeros(0)
        xy = np.stack([r.position(t) for r in active])
        radius = np.array([r.radius_px or self.led_spot_radius_px for r in active])
        gain = np.array([r.gain for r in active])
        return self.render_model.arena_to_pixels(xy), radius, gain

    # ------------------------------------------------------------------ rendering

    def is_dropped(self, index: int | None) -> bool:
        """Whether the frame with this index is dropped (draws from the drop generators): in
        ``drop_frames``, a random drop (``drop_probability``), or part of a burst of dropped
        frames (the profile's ``drop_burst_per_frame``, ``drop_burst_frames``)."""
        if self._burst_left > 0:
            self._burst_left -= 1
            return True
        burst = self.profile.drop_burst_per_frame
        if burst > 0 and self._burst_rng.random() < burst:
            self._burst_left = self.profile.drop_burst_frames - 1
            return True
        if index is not None and index in self.drop_frames:
            return True
        return self.drop_probability > 0 and self._drop_rng.random() < self.drop_probability

    def render(
        self,
        poses: np.ndarray,
        t: float,
        *,
        index: int | None = None,
        pose_rate: np.ndarray | None = None,
        out: np.ndarray | None = None,
    ) -> np.ndarray | None:
        """(H, W) uint8 frame of the robots at ``poses`` ((n, 3) m, rad, fleet order; a NaN row =
        robot absent) at time ``t`` (s, the middle of the exposure); None when the frame is
        dropped (``index`` is the frame number checked against ``drop_frames``).

        Motion blur (a profile with an exposure time) needs the robots' motion: ``pose_rate``
        (n, 3) m/s, m/s, rad/s; when not given it is the difference to the previous call's
        poses if that was at most 0.1 s earlier (the simulator renders every frame), else 0.

        ``out``: a C-contiguous (H, W) uint8 array to render into and return (the simulator
        reuses one buffer: a fresh 10-Mpx array costs its page faults every frame)."""
        poses = self._poses(poses)
        rate = self._rate(poses, t, pose_rate)
        if self.is_dropped(index):
            self.dropped += 1
            return None
        if self._realistic is not None:
            return self._paint_scene(self._render_realistic(poses, t, rate, out), t)
        uv, ids = self.spot_centres(poses, t)
        ruv, rradius, rgain = self.reflection_centres(t)
        radius = np.concatenate([np.full(uv.shape[0], self.led_spot_radius_px), rradius])
        gain = np.concatenate([self.led_gains[ids[:, 0], ids[:, 1]], rgain * self.led_gain])
        # the spot size comes from the optics at the nominal LED brightness; a dimmer LED
        # (jitter) gives a smaller saturated disc, as on the real sensor
        nominal = np.concatenate([np.full(uv.shape[0], self.led_gain), rgain * self.led_gain])
        img = self.render_spots(np.concatenate([uv, ruv]), radius, gain, nominal_gain=nominal)
        if out is not None:
            np.copyto(out, img)
            img = out
        return self._paint_scene(img, t)

    def prepare(self, out: np.ndarray, *, kept: bool = False) -> bool:
        """Lay the background of a coming frame into the buffer ``out`` ahead of time (the
        realistic profile's noise bands; :meth:`RealisticRenderer.prepare`): a later
        :meth:`render` into ``out`` only draws the robots. Render into prepared buffers in the
        order they were prepared. ``kept``: ``out`` holds the last frame rendered into it,
        untouched since (then only what changes is redrawn; not after intruders, which this
        camera paints over the frame). False when there is nothing to prepare (the ideal
        camera, fresh noise, ``out`` prepared already)."""
        if self._realistic is None:
            return False
        painted = self.intruders is not None and len(self.intruders) > 0
        return self._realistic.prepare(out, kept=kept and not painted)

    def _rate(self, poses: np.ndarray, t: float, pose_rate: np.ndarray | None) -> np.ndarray:
        previous, self._previous = self._previous, (float(t), poses.copy())
        if pose_rate is not None:
            rate = np.asarray(pose_rate, np.float64)
            if rate.shape != (self.n, 3):
                raise ValueError(f"pose_rate must be ({self.n}, 3), got {rate.shape}")
            return np.nan_to_num(rate)
        if previous is None or not 0 < t - previous[0] <= 0.1 or self.profile.exposure_s == 0:
            return np.zeros((self.n, 3))
        dt = t - previous[0]
        d = poses - previous[1]
        d[:, 2] = np.angle(np.exp(1j * d[:, 2]))
        return np.nan_to_num(d / dt)

    def _render_realistic(
        self, poses: np.ndarray, t: float, rate: np.ndarray, out: np.ndarray | None = None
    ) -> np.ndarray:
        """Spots of every lit LED over the exposure (motion blur, blinking during it), their
        brightness (spread, fall-off with viewing angle, vignetting), then the renderer."""
        p = self.profile
        model = self.render_model
        S = p.exposure_substeps if p.exposure_s > 0 else 1
        offsets = ((np.arange(S) + 0.5) / S - 0.5) * p.exposure_s  # s from the frame time
        robot, led = np.nonzero(self.in_view(poses, t))
        lit = np.stack([self.led_on(t + o)[robot, led] for o in offsets])  # (S, m)
        sub = poses[None, robot] + offsets[:, None, None] * rate[None, robot]  # (S, m, 3)
        c, s_ = np.cos(sub[..., 2]), np.sin(sub[..., 2])
        bx, by = LED_BODY[led, 0], LED_BODY[led, 1]
        xy = np.stack([sub[..., 0] + c * bx - s_ * by, sub[..., 1] + s_ * bx + c * by], axis=-1)
        m = robot.size
        refl_xy = [r.position(t) for r in self.reflections if r.t_start <= t < r.t_end]
        refl = [r for r in self.reflections if r.t_start <= t < r.t_end]
        if refl:
            rxy = np.stack(refl_xy)
            xy = np.concatenate([xy, np.broadcast_to(rxy, (S, len(refl), 2))], axis=1)
            lit = np.concatenate([lit, np.ones((S, len(refl)), bool)], axis=1)
        uv = model.arena_to_pixels(xy.reshape(-1, 2)).reshape(S, -1, 2)
        mid_xy = xy.mean(axis=0)
        mid_uv = uv.mean(axis=0)
        # brightness: per LED spread, the LED's emission towards the camera, vignetting
        tan = np.linalg.norm(apply_homography(model.K_inv @ model.H, mid_xy), axis=1)
        falloff = (1.0 + tan * tan) ** (-0.5 * p.led_falloff_exponent)
        rho = np.hypot(mid_uv[:, 0] - model.K[0, 2], mid_uv[:, 1] - model.K[1, 2])
        vignette = 1.0 - p.vignetting_at_corner * (rho / self._realistic.rho_corner) ** 2
        base = np.concatenate(
            [self.led_gains[robot, led], np.array([r.gain * self.led_gain for r in refl])]
        )
        gain = base * falloff * np.clip(vignette, 0.0, 1.0)
        nominal = np.concatenate(
            [np.full(m, self.led_gain), np.array([r.gain * self.led_gain for r in refl])]
        )
        weight = lit.astype(np.float64) / S
        bloom = p.bloom_fraction * gain * weight.sum(axis=0)
        radius = np.concatenate(
            [np.full(m, p.led_spot_radius_px), [r.radius_px or p.led_spot_radius_px for r in refl]]
        )
        return self._realistic.render(uv, weight, gain, nominal, mid_uv, bloom, radius, out=out)

    def capture(
        self, poses: np.ndarray, t: float, index: int, *, out: np.ndarray | None = None
    ) -> Frame | None:
        """:meth:`render` wrapped in a Frame (None when dropped; ``out`` as there). The stamp is
        ``t`` plus the profile's stamp jitter (uniform in +-``stamp_jitter_s``; exactly ``t``
        when 0)."""
        image = self.render(poses, t, index=index, out=out)
        if image is None:
            return None
        return Frame(int(index), self.stamp(t), image)

    def stamp(self, t: float) -> float:
        """The stamp a frame exposed at ``t`` (s) gets: ``t`` + the jitter (one draw)."""
        j = self.profile.stamp_jitter_s
        if j == 0:
            return float(t)
        return float(t + self._stamp_rng.uniform(-j, j))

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


def _densify(points: np.ndarray, *, closed: bool, step: float = 0.01) -> np.ndarray:
    """Points every ``step`` m along a polyline (closed: back to the first), so that its image
    follows the lens distortion."""
    pts = np.vstack([points, points[:1]]) if closed else points
    out = []
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        k = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        out.append(a + np.linspace(0.0, 1.0, k, endpoint=False)[:, None] * (b - a))
    out.append(pts[-1:])
    return np.vstack(out)

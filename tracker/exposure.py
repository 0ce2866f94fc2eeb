"""The LED exposure assistant's measurements (``swarmstage camera expose``, docs/lab.md).

With the robots standing in view and identified (their poses from the tracker), each candidate
exposure's frames are measured robot by robot at the pixels of the always-lit R and F LEDs
(body frame (-18, 0) and (+18, 0) mm, tracker.tracks), and over the background (every pixel
farther than ``clear_px`` from every robot's LEDs):

- ``detected`` (n,) fraction of the frames in which both of the robot's R and F LEDs are a blob of
  the tracker's detector within ``reach_px`` of where they should be;
- ``peak`` (n,) the brightest grey level at either LED over the frames (saturation: 255);
- ``contrast`` (n,) the smaller LED's peak minus the detector's level there (grey levels);
- ``background`` the frames' worst 99.9th percentile of (grey level - detection level) over the
  background pixels: below 0 means the background stays below the detection level.

An exposure passes when every robot is detected in every frame with its peaks below saturation
and the background below the detection level; the assistant takes the shortest that passes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tracker.camera_model import CameraModel
from tracker.detect import BlobDetector, DetectorConfig

LED_RF = np.array([[-0.018, 0.0], [0.018, 0.0]])  # body frame, m (x forward, y left)
LED_C = np.array([-0.018, 0.015])


def led_pixels(model: CameraModel, poses: np.ndarray, body: np.ndarray = LED_RF) -> np.ndarray:
    """(n, k, 2) pixel positions of the LEDs ``body`` (k, 2) of robots at ``poses`` (n, 3)."""
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    x = poses[:, None, 0] + c[:, None] * body[None, :, 0] - s[:, None] * body[None, :, 1]
    y = poses[:, None, 1] + s[:, None] * body[None, :, 0] + c[:, None] * body[None, :, 1]
    xy = np.stack([x, y], axis=-1).reshape(-1, 2)
    return model.arena_to_pixels(xy).reshape(poses.shape[0], body.shape[0], 2)


@dataclass(frozen=True)
class Margins:
    """One exposure's measurements (module docstring); arrays (n,) in the robots' order."""

    exposure_us: float
    detected: np.ndarray
    peak: np.ndarray
    contrast: np.ndarray
    background: float
    saturation: int = 255

    @property
    def passes(self) -> bool:
        return bool(
            np.all(self.detected >= 1.0)
            and np.all(self.peak < self.saturation)
            and self.background < 0
        )

    def why_not(self) -> str:
        """What fails, in words ("" when it passes)."""
        out = []
        if np.any(self.detected < 1.0):
            out.append(f"{int(np.sum(self.detected < 1.0))} robot(s) not always detected")
        if np.any(self.peak >= self.saturation):
            out.append(f"{int(np.sum(self.peak >= self.saturation))} robot(s) saturated")
        if self.background >= 0:
            out.append(f"background {self.background:+.0f} grey over the detection level")
        return "; ".join(out)


def measure(
    images: Sequence[np.ndarray],
    model: CameraModel,
    poses: np.ndarray,
    exposure_us: float,
    *,
    detector: DetectorConfig | None = None,
    reach_px: float = 2.5,
    clear_px: float = 14.0,
    saturation: int = 255,
) -> Margins:
    """Margins of ``images`` (each (H, W) uint8) of robots standing at ``poses`` (n, 3)."""
    uv = led_pixels(model, poses)  # (n, 2, 2)
    n = poses.shape[0]
    h, w = images[0].shape
    # background mask: every pixel clear of every robot's three LEDs
    allc = np.concatenate([uv, led_pixels(model, poses, LED_C[None])], axis=1).reshape(-1, 2)
    clear = np.ones((h, w), dtype=bool)
    r = int(np.ceil(clear_px))
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    disk = xx**2 + yy**2 <= clear_px**2
    for u, v in np.rint(allc).astype(int):
        y0, y1, x0, x1 = max(v - r, 0), min(v + r + 1, h), max(u - r, 0), min(u + r + 1, w)
        if y0 < y1 and x0 < x1:
            clear[y0:y1, x0:x1] &= ~disk[y0 - (v - r) : y1 - (v - r), x0 - (u - r) : x1 - (u - r)]
    ui = np.clip(np.rint(uv[..., 0]).astype(int), 0, w - 1)  # (n, 2)
    vi = np.clip(np.rint(uv[..., 1]).astype(int), 0, h - 1)
    hits = np.zeros(n)
    peak = np.zeros(n)
    contrast = np.full(n, np.inf)
    background = -np.inf
    for image in images:
        det = BlobDetector(detector)
        blobs = det(image)
        level = det.level
        assert level is not None
        if len(blobs):
            d = np.linalg.norm(uv[:, :, None, :] - blobs.uv[None, None], axis=-1)  # (n, 2, m)
            both = (d.min(axis=2) <= reach_px).all(axis=1)
        else:
            both = np.zeros(n, dtype=bool)
        hits += both
        # peaks in a 5x5 window around each LED
        win = np.stack(
            [
                image[np.clip(vi + dv, 0, h - 1), np.clip(ui + du, 0, w - 1)]
                for dv in range(-2, 3)
                for du in range(-2, 3)
            ]
        ).max(axis=0)  # (n, 2)
        peak = np.maximum(peak, win.max(axis=1))
        contrast = np.minimum(contrast, (win.astype(float) - level[vi, ui]).min(axis=1))
        excess = image[clear].astype(np.float64) - level[clear]
        background = max(background, float(np.percentile(excess, 99.9)))
    return Margins(
        float(exposure_us), hits / len(images), peak, contrast, background, int(saturation)
    )


def ladder(min_us: float, max_us: float, ratio: float) -> np.ndarray:
    """Candidate exposures (us), ascending, from ``min_us`` by factors of ``ratio``."""
    if not (0 < min_us <= max_us and ratio > 1):
        raise ValueError(f"need 0 < min <= max and ratio > 1, got {min_us}, {max_us}, {ratio}")
    k = int(np.floor(np.log(max_us / min_us) / np.log(ratio) + 1e-9))
    return min_us * ratio ** np.arange(k + 1)

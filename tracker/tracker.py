"""The tracker: frames in, robot poses with locked IDs out (docs/architecture.md section 5).

Per frame: validate the image, detect blobs (``tracker.detect``), map their centroids to arena
metres (``CameraModel``: undistortion, inverse homography), pair R/F with C and associate them to
tracks (``tracker.tracks``), feed every track's C sample to the ID decoder (``tracker.decode``)
and report one row per known robot.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tracker.camera_model import CameraModel, apply_homography
from tracker.decode import CodeDecoder, DecoderConfig
from tracker.detect import DetectorConfig, detect_blobs
from tracker.frames import Frame, FrameError, validate_frame
from tracker.ledcode import validate_codebook
from tracker.tracks import TrackConfig, TrackManager

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrackedPoses:
    """The tracker's output for one frame.

    ``frame`` index, ``stamp`` (s); per row: ``ids`` (k,) int64 robot id (-1 for a track whose ID
    is not locked yet), ``poses`` (k, 3) float64 [x, y, theta] arena metres / radians (theta in
    (-pi, pi]), ``age`` (k,) s since the robot was last seen (0 = seen in this frame), ``valid``
    (k,) seen now or coasting within the limit (False: lost, pose = last known), ``locked`` (k,)
    the ID is locked and verified: only these rows may be used as that robot's pose.
    Rows: every fleet robot that has been locked at least once (fleet order), then the tracks
    still decoding their ID."""

    frame: int
    stamp: float
    ids: np.ndarray
    poses: np.ndarray
    age: np.ndarray
    valid: np.ndarray
    locked: np.ndarray

    def published(self) -> tuple[np.ndarray, np.ndarray]:
        """(ids (j,), poses (j, 3)) of the rows with a locked ID."""
        return self.ids[self.locked], self.poses[self.locked]


@dataclass
class TrackerCounters:
    frames: int = 0  # frames processed (good ones)
    skipped_frames: int = 0  # bad frames: wrong size/type, unreadable, stamp going backwards
    blobs: int = 0  # blobs detected, all frames
    stray_blobs: int = 0  # blobs that belonged to no tracked robot
    swaps_repaired: int = 0  # tracks whose locked ID was corrected to another robot's
    skip_reasons: list[str] = field(default_factory=list)  # the last few reasons


class Tracker:
    """Tracks the fleet in frames of one calibrated camera.

    ``camera_model``: the CameraModel (image size, intrinsics, distortion, homography);
    ``codes``: the fleet's codewords, ``ids`` the robot ids in the same order; ``bit_period`` s
    per code bit; ``fps`` the camera's nominal frame rate.
    """

    def __init__(
        self,
        camera_model: CameraModel,
        codes: Sequence[str],
        ids: Sequence[int],
        bit_period: float,
        *,
        fps: float = 30.0,
        detector: DetectorConfig | None = None,
        tracks: TrackConfig | None = None,
        decoder: DecoderConfig | None = None,
    ) -> None:
        if len(codes) != len(ids) or len(ids) == 0:
            raise ValueError(f"need one code per id, got {len(codes)} codes, {len(ids)} ids")
        if len(set(int(i) for i in ids)) != len(ids):
            raise ValueError("robot ids must be unique")
        validate_codebook(list(codes))  # CodeError (a ValueError) naming the offending codes
        self.model = camera_model
        self.ids = np.asarray(ids, dtype=np.int64)
        self.detector = detector or DetectorConfig()
        self.tracks = TrackManager(tracks)
        self.decoder = CodeDecoder(
            list(codes), bit_period, 1.0 / fps, decoder, self.tracks.capacity
        )
        n = self.ids.size
        self.known = np.zeros(n, dtype=bool)  # ever locked
        self.last_pose = np.zeros((n, 3))
        self.last_seen = np.full(n, -np.inf)
        self.counters = TrackerCounters()
        self.last_stamp = -np.inf

    # ------------------------------------------------------------------ counters as attributes

    @property
    def frames(self) -> int:
        return self.counters.frames

    @property
    def skipped_frames(self) -> int:
        return self.counters.skipped_frames

    @property
    def blobs(self) -> int:
        return self.counters.blobs

    @property
    def stray_blobs(self) -> int:
        return self.counters.stray_blobs

    @property
    def swaps_repaired(self) -> int:
        return self.decoder.repairs

    # ------------------------------------------------------------------ per frame

    def process(self, frame: Frame | tuple[Any, int, float]) -> TrackedPoses:
        """Track one frame (a Frame, or ``(image, index, stamp)``). A bad frame (wrong size or
        type, unreadable, stamp not after the previous one) is counted, logged and treated as a
        frame in which nothing was seen: the tracks coast. Never raises for a bad frame."""
        if isinstance(frame, Frame):
            image, index, stamp = frame.image, frame.index, frame.stamp
        else:
            image, index, stamp = frame
        index, stamp = int(index), float(stamp)
        if not np.isfinite(stamp) or stamp <= self.last_stamp:
            self._skip(index, f"stamp {stamp} not after the previous {self.last_stamp}")
            return self._report(index, max(stamp, self.last_stamp) if np.isfinite(stamp) else 0.0)
        try:
            image = validate_frame(image, self.model.width, self.model.height)
        except FrameError as e:
            self._skip(index, str(e))
            image = None
        self.last_stamp = stamp
        if image is None:
            xy = np.zeros((0, 2))
        else:
            blobs = detect_blobs(image, self.detector)
            self.counters.frames += 1
            self.counters.blobs += len(blobs)
            xy = self._to_arena(blobs.uv)
        samples, born, lost, used = self.tracks.step(stamp, xy)
        if image is not None:
            self.counters.stray_blobs += int((~used).sum())
        self._retire(lost)
        if self.decoder.capacity < self.tracks.capacity:
            self.decoder.grow(self.tracks.capacity)
        self.decoder.reset(born)
        self.decoder.push(stamp, samples, self.tracks.alive)
        self.counters.swaps_repaired = self.decoder.repairs
        return self._report(index, stamp)

    def _to_arena(self, uv: np.ndarray) -> np.ndarray:
        if uv.shape[0] == 0:
            return np.zeros((0, 2))
        return apply_homography(self.model.H_inv, self.model.undistort(uv, refine=False))

    def _skip(self, index: int, reason: str) -> None:
        self.counters.skipped_frames += 1
        self.counters.skip_reasons = (self.counters.skip_reasons + [f"{index}: {reason}"])[-10:]
        log.warning("tracker: frame %d skipped: %s", index, reason)

    def _retire(self, lost: np.ndarray) -> None:
        """Tracks dropped after coasting too long: remember their robots' last poses."""
        if lost.size == 0:
            return
        code = self.decoder.lock_code[lost]
        has = code >= 0
        self.last_pose[code[has], :2] = self.tracks.pos[lost[has]]
        self.last_pose[code[has], 2] = self.tracks.theta[lost[has]]
        self.last_seen[code[has]] = self.tracks.t_seen[lost[has]]
        self.decoder.reset(lost)

    def _report(self, index: int, stamp: float) -> TrackedPoses:
        tr, dec = self.tracks, self.decoder
        alive = tr.alive
        pos, theta = tr.predict(stamp)
        age = stamp - tr.t_seen
        seen_now = age <= 0
        pos = np.where(seen_now[:, None], tr.pos, pos)
        theta = np.where(seen_now, tr.theta, theta)
        code = np.where(alive, dec.lock_code[: tr.capacity], -1)
        held = np.flatnonzero(code >= 0)
        self.known[code[held]] = True
        # robots on a live track: keep their last pose current
        self.last_pose[code[held], :2] = pos[held]
        self.last_pose[code[held], 2] = theta[held]
        self.last_seen[code[held]] = tr.t_seen[held]
        n = self.ids.size
        slot_of = np.full(n, -1, dtype=np.int64)
        slot_of[code[held]] = held
        robots = np.flatnonzero(self.known)
        on_track = slot_of[robots] >= 0
        r_age = stamp - self.last_seen[robots]
        r_locked = np.zeros(robots.size, dtype=bool)
        pub = dec.published()[: tr.capacity]
        r_locked[on_track] = pub[slot_of[robots[on_track]]]
        pending = np.flatnonzero(alive & (code < 0))
        ids = np.concatenate([self.ids[robots], np.full(pending.size, -1, dtype=np.int64)])
        poses = np.concatenate(
            [self.last_pose[robots], np.column_stack([pos[pending], theta[pending]])]
        )
        ages = np.concatenate([np.maximum(r_age, 0.0), np.maximum(age[pending], 0.0)])
        valid = np.concatenate([on_track, np.ones(pending.size, dtype=bool)])
        locked = np.concatenate([r_locked, np.zeros(pending.size, dtype=bool)])
        return TrackedPoses(int(index), float(stamp), ids, poses, ages, valid, locked)

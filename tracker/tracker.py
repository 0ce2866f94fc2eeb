"""The tracker: frames in, robot poses with locked IDs out (docs/architecture.md section 5).

Per frame: validate the image, detect blobs (``tracker.detect``: local threshold over the
background, merged blobs split), map their centroids to arena metres (``CameraModel``'s
undistortion by table, ``UndistortTable``, then the inverse homography), flag the blobs on
learned static hot spots (``tracker.hotspots``), pair R/F with C and associate them to tracks
(``tracker.tracks``), feed every track's C sample to the ID decoder (``tracker.decode``) and
report one row per known robot, plus the robot-shaped detections that have no verified ID
(``TrackedPoses.anonymous``).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from tracker.camera_model import CameraModel, UndistortTable
from tracker.decode import CodeDecoder, DecoderConfig
from tracker.detect import BlobDetector, DetectorConfig
from tracker.frames import Frame, FrameError, validate_frame
from tracker.hotspots import HotSpotConfig, HotSpots
from tracker.ledcode import validate_codebook
from tracker.stages import StageClock
from tracker.tracks import TrackConfig, TrackManager, wrap_angle
from tracker.unidentified import UnidentifiedConfig, UnidentifiedRobots

log = logging.getLogger(__name__)


# m: a lost robot's LEDs lie within this of its last pose: the LEDs' offsets from the centre
# (up to ~25 mm) plus how far the track coasted on past where the robot stopped (45 mm seen)
LOST_ROBOT_REACH = 0.08
# s: a C LED came back after a frame without it at most this long ago (every codeword lights and
# darkens C within a period; a 16-bit code at 15 bit/s is 1.07 s)
C_BLINK_WITHIN = 2.0


@dataclass(frozen=True)
class TrackedPoses:
    """The tracker's output for one frame.

    ``frame`` index, ``stamp`` (s, the frame's stamp as given). Per row: ``ids`` (k,) int64 robot
    id (-1 for a track whose ID is not locked yet), ``poses`` (k, 3) float64 [x, y, theta] arena
    metres / radians (theta in (-pi, pi]), ``age``, ``valid``, ``locked`` (k,):

    - ``age`` (s): this frame's stamp minus the stamp of the last frame in which the robot was
      *detected* (its R/F pair matched to its track). ``age == 0`` exactly when it was detected
      in this frame: the pose is this frame's measurement. ``age > 0``: it was not detected in
      this frame (occluded, out of view, a bad frame; a dropped frame simply never arrives, so
      the next frame's age grows by the gap): the pose is a *coast*, the track's prediction to
      this stamp along its arc (constant speed and turn rate) while ``valid``, else the last
      detected pose.
    - ``valid``: the robot is on a live track, detected now or coasting for at most the track's
      ``max_coast`` (0.5 s by default) since its last detection. False: the track is lost and the
      pose is where the robot was last detected.
    - ``locked``: the row's ID is locked and verified (not in doubt after a contradicting code
      sample): only these rows may be used as that robot's pose. A coasting track stays locked.

    Rows: every fleet robot that has been locked at least once (fleet order), then the tracks
    still decoding their ID (``ids`` -1, ``valid`` True).

    ``anonymous`` (a, 3) float64 [x, y, theta]: robots without a verified ID. First the
    robot-shaped detections of *this frame* -- tracks still decoding, locked tracks whose ID is
    in doubt, and R/F pairs (36 mm apart) that no track took and that are not on learned hot
    spots (one per robot: pairs within a robot radius of a track or of each other are merged);
    then the earlier ones not detected now whose LEDs are still there (``tracker.unidentified``:
    at their last detected pose). theta is the heading when the C LED told front from back,
    else the R/F axis (front/back unknown). The glue publishes them as obstacles so that a
    robot just put down is avoided before its ID is known."""

    frame: int
    stamp: float
    ids: np.ndarray
    poses: np.ndarray
    age: np.ndarray
    valid: np.ndarray
    locked: np.ndarray
    anonymous: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    def published(self) -> tuple[np.ndarray, np.ndarray]:
        """(ids (j,), poses (j, 3)) of the rows with a locked ID."""
        return self.ids[self.locked], self.poses[self.locked]


@dataclass
class TrackerCounters:
    frames: int = 0  # frames processed (good ones)
    skipped_frames: int = 0  # bad frames: wrong size/type, unreadable, stamp going backwards
    blobs: int = 0  # blobs detected, all frames
    stray_blobs: int = 0  # blobs that belonged to no tracked robot
    hot_blobs: int = 0  # blobs on learned static hot spots (a subset of the strays, mostly)
    swaps_repaired: int = 0  # tracks whose locked ID was corrected to another robot's
    skip_reasons: list[str] = field(default_factory=list)  # the last few reasons


class Tracker:
    """Tracks the fleet in frames of one calibrated camera.

    ``camera_model``: the CameraModel (image size, intrinsics, distortion, homography);
    ``codes``: the fleet's codewords, ``ids`` the robot ids in the same order; ``bit_period`` s
    per code bit; ``fps`` the camera's nominal frame rate; ``exposure`` the camera's exposure
    time, s (the ID decoder allows for a C LED switching during it: see ``tracker.decode``;
    ``simrobots``' realistic camera exposes 8 ms, its ideal one is instantaneous). An explicit
    ``decoder`` config takes its own ``exposure``.
    """

    def __init__(
        self,
        camera_model: CameraModel,
        codes: Sequence[str],
        ids: Sequence[int],
        bit_period: float,
        *,
        fps: float = 30.0,
        exposure: float = 0.0,
        detector: DetectorConfig | None = None,
        tracks: TrackConfig | None = None,
        decoder: DecoderConfig | None = None,
        hot_spots: HotSpotConfig | None = None,
        unidentified: UnidentifiedConfig | None = None,
    ) -> None:
        if len(codes) != len(ids) or len(ids) == 0:
            raise ValueError(f"need one code per id, got {len(codes)} codes, {len(ids)} ids")
        if len(set(int(i) for i in ids)) != len(ids):
            raise ValueError("robot ids must be unique")
        validate_codebook(list(codes))  # CodeError (a ValueError) naming the offending codes
        self.model = camera_model
        self.ids = np.asarray(ids, dtype=np.int64)
        self.detector = detector or DetectorConfig()
        self.detect = BlobDetector(self.detector)
        self.tracks = TrackManager(tracks)
        self.hot_spots = HotSpots(hot_spots)
        self.unidentified = UnidentifiedRobots(unidentified)
        self.decoder = CodeDecoder(
            list(codes),
            bit_period,
            1.0 / fps,
            decoder or DecoderConfig(exposure=exposure),
            self.tracks.capacity,
        )
        n = self.ids.size
        self.known = np.zeros(n, dtype=bool)  # ever locked
        self.last_pose = np.zeros((n, 3))
        self.last_seen = np.full(n, -np.inf)
        self.counters = TrackerCounters()
        self.last_stamp = -np.inf
        self.to_arena_table = UndistortTable(self.model)  # blob centroids -> arena metres
        centre = np.array([[0.5 * (self.model.width - 1), 0.5 * (self.model.height - 1)]])
        h = 0.5
        du = self._to_arena(centre + [h, 0.0]) - self._to_arena(centre - [h, 0.0])
        dv = self._to_arena(centre + [0.0, h]) - self._to_arena(centre - [0.0, h])
        self._jacobian = np.stack([du[0], dv[0]], axis=1) / (2 * h)  # d(x, y) / d(u, v), m/px
        self.stages: StageClock | None = None  # time_stages()
        self._gone = np.zeros((0, 4))  # tracks lost lately: [x, y, theta, stamp lost]

    def time_stages(self, clock: StageClock | None) -> None:
        """Time every frame's stages with ``clock`` (None: stop): after ``process``,
        ``clock.seconds`` holds this frame's time per stage (``swarmstage bench``). Stages:
        ``validate`` (the frame's checks), ``detect.background`` (the background refresh,
        every ``background_every`` frames), ``detect.threshold``, ``detect.blobs``,
        ``to_arena`` (undistortion, homography), ``tracks`` (hot-spot lookup, pairing,
        association), ``hot_spots`` (learning), ``decode`` (the ID decoder), ``report`` (rows
        and anonymous detections)."""
        self.stages = clock
        self.detect.stages = clock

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
        st = self.stages
        if st is not None:
            st.start()
        if not np.isfinite(stamp) or stamp <= self.last_stamp:
            self._skip(index, f"stamp {stamp} not after the previous {self.last_stamp}")
            return self._report(index, max(stamp, self.last_stamp) if np.isfinite(stamp) else 0.0)
        try:
            image = validate_frame(image, self.model.width, self.model.height)
        except FrameError as e:
            self._skip(index, str(e))
            image = None
        self.last_stamp = stamp
        if st is not None:
            st.lap("validate")
        if image is None:
            xy = np.zeros((0, 2))
        else:
            blobs = self.detect(image)
            self.counters.frames += 1
            self.counters.blobs += len(blobs)
            xy = self._to_arena(blobs.uv)
            if st is not None:
                st.lap("to_arena")
        hot = self.hot_spots.match(xy)
        samples, born, lost, used = self.tracks.step(stamp, xy, hot, self.hot_spots.masked)
        if st is not None:
            st.lap("tracks")
        if image is not None:
            self.counters.stray_blobs += int((~used).sum())
            self.counters.hot_blobs += int(hot.sum())
            pairs = self.tracks.pairs
            robot_end = np.zeros(xy.shape[0], dtype=bool)
            if len(pairs):
                # the ends of every R/F pair off the learned spots, with C beside it or not: a
                # robot whose C is never seen (covered, unreadable) is a pair without C, and
                # its R and F were learned after learn_time (issue 17). Two reflections 36 mm
                # apart stay an anonymous robot (an obstacle), not a robot hidden for good.
                with_c = ((pairs.c_a >= 0) | (pairs.c_b >= 0)) | ~pairs.hot_end
                robot_end[pairs.ends[with_c].ravel()] = True
                # the blobs at a pair's C places too: a robot standing still and not yet
                # identified would otherwise have its C LED learned after learn_time, then its
                # C is unreadable in the zone (no ID, ever) and its R and F follow
                for c in (pairs.c_a, pairs.c_b):
                    robot_end[c[(c >= 0) & ~pairs.hot_end]] = True
            robot_end |= self._near_lost_robots(xy, stamp)
            # and the blobs around a robot detected by one end: the LED that merged with a
            # reflection is a stray there, and must not be learned while the robot stands
            robot_end |= self._near_partial(xy)
            # and the LEDs of an unidentified robot remembered there (tracker.unidentified)
            robot_end |= self.unidentified.near(xy)
            self.hot_spots.update(stamp, xy, ~used, robot_end, self._arena_cov(blobs, ~used))
            if st is not None:
                st.lap("hot_spots")
        # a track lost this frame: where its robot was last detected, remembered below while
        # a blinking blob (its C) is still there (tracker.unidentified)
        gone = np.column_stack([self.tracks.pos[lost], self.tracks.theta[lost]])
        self._retire(lost)
        free = blink = None
        if image is not None:
            free = xy[~(hot | used)]  # blobs no track took, off the hot spots
            blink = self.hot_spots.blinking(free, stamp, C_BLINK_WITHIN)
            # a robot seen by R and C alone (F merged with a reflection, or occluded) starts a
            # track too, so that its ID is read and it is identified although it never shows
            # an R/F pair (issue 17)
            rc = self._r_and_c(free, blink, np.zeros((0, 3)), both=False)
            if rc.shape[0]:
                more = self.tracks.birth(stamp, rc)
                if more.size:
                    if samples.size < self.tracks.capacity:
                        pad = np.full(self.tracks.capacity - samples.size, -1, np.int8)
                        samples = np.concatenate([samples, pad])
                    samples[more] = 1  # C is lit: it blinked and is seen now
                    born = np.concatenate([born, more])
        if self.decoder.capacity < self.tracks.capacity:
            self.decoder.grow(self.tracks.capacity)
        self.decoder.reset(born)
        self.decoder.push(stamp, samples, self.tracks.alive)
        self.counters.swaps_repaired = self.decoder.repairs
        if st is not None:
            st.lap("decode")
        anonymous = None
        if free is not None and blink is not None:
            found = self._anonymous(used)
            found = np.concatenate([found, self._r_and_c(free, blink, found)])
            # a robot whose track was lost (its LEDs merged with a reflection, say: issue 17)
            # is an anonymous robot where it was last detected once its C is seen blinking
            # there (within C_BLINK_WITHIN of the loss: its C was its track's, and blinks
            # anew as a free blob), then remembered while it blinks, instead of nothing
            self._gone = np.concatenate(
                [self._gone, np.column_stack([gone, np.full(len(gone), stamp)])]
            )
            self._gone = self._gone[self._gone[:, 3] >= stamp - C_BLINK_WITHIN]
            if self._gone.shape[0]:
                near = np.linalg.norm(self._gone[:, None, :2] - free[None, blink], axis=2)
                there = (near < self.unidentified.cfg.reach).any(axis=1)
                found = np.concatenate([found, self._gone[there, :3]])
                self._gone = self._gone[~there]
            # its LEDs are still there: an untaken blob within reach that blinked lately (C's
            # code). A steady one is a reflection: campaign episode 149 had a robot picked up
            # beside a reflection, the reflection (kept unlearned by the memory) kept the
            # memory for 25 s, on another robot's goal
            anonymous = self.unidentified.update(stamp, found, free[blink], self._identified_now())
        out = self._report(index, stamp, anonymous)
        if st is not None:
            st.lap("report")
        return out

    def _near_lost_robots(self, xy: np.ndarray, stamp: float) -> np.ndarray:
        """(b,) bool: blobs within ``LOST_ROBOT_REACH`` of where a robot off its track was last
        seen. A robot whose track is lost stands still there (the planner stops it), and its
        LEDs, strays now, must not be learned as reflections: campaign episode 34 had a robot
        put down and lost, standing visible for 14 s, learned as three hot spots and never
        tracked again. Such blobs restart their count like a robot's own (tracker.hotspots)."""
        tr = self.tracks
        code = self.decoder.lock_code[: tr.capacity]  # the decoder grows after this frame's births
        on_track = np.zeros(self.ids.size, dtype=bool)
        on_track[code[tr.alive[: code.size] & (code >= 0)]] = True
        lost = self.known & ~on_track
        if not lost.any() or xy.shape[0] == 0:
            return np.zeros(xy.shape[0], dtype=bool)
        at = self.last_pose[lost, :2]  # (l, 2) m
        d = np.linalg.norm(xy[:, None, :] - at[None, :, :], axis=2)
        near = d < LOST_ROBOT_REACH
        # only while the robot is still there: a blob near it blinks (C's code) or an R/F pair
        # lies there (C hidden). A robot picked up takes both away, and a reflection beside
        # where it stood is learned again (else it stayed a stray for good)
        there = (near & self.hot_spots.blinking(xy, stamp, C_BLINK_WITHIN)[:, None]).any(axis=0)
        pairs = self.tracks.pairs
        if len(pairs):
            dp = np.linalg.norm(pairs.mid[:, None, :] - at[None, :, :], axis=2)
            there |= (dp < LOST_ROBOT_REACH).any(axis=0)
        return (near & there[None, :]).any(axis=1)

    def _near_partial(self, xy: np.ndarray) -> np.ndarray:
        """(b,) bool: blobs within ``LOST_ROBOT_REACH`` of a track detected by one end in this
        frame (tracker.tracks: its other LED merged with a reflection or hidden)."""
        tr = self.tracks
        sel = tr.partial[: tr.capacity] & tr.alive
        if not sel.any() or xy.shape[0] == 0:
            return np.zeros(xy.shape[0], dtype=bool)
        d = np.linalg.norm(xy[:, None, :] - tr.pos[sel][None], axis=2)
        return d.min(axis=1) < LOST_ROBOT_REACH

    def _r_and_c(
        self, pts: np.ndarray, blink: np.ndarray, found: np.ndarray, *, both: bool = True
    ) -> np.ndarray:
        """(a, 3) robots seen only by their R and C LEDs: two of ``pts`` (m, 2) m (the blobs no
        track took, off the hot spots), ``c_offset`` apart (+- ``c_tolerance``), one of them
        blinking (``blink`` (m,) bool, tracker.hotspots: C's code; a reflection is steady).
        F is missing -- merged with a reflection, or occluded -- so no R/F pair is found: a
        robot standing still from the start with F on a reflection was otherwise never seen at
        all (tests/tracker/test_unidentified.py). The
        blinking blob is C: the robot's centre is ``led_spacing / 2`` from R along R->F, which
        is C->R turned by -90 degrees; both readings when both blink. Leaves out those within
        ``birth_clearance`` of ``found`` (a, 3) or of a track seen now. ``both=False``: only
        the pairs of which exactly one blob blinks (a track is born from those)."""
        cfg = self.tracks.cfg
        if pts.shape[0] < 2:
            return np.zeros((0, 3))
        pairs = cKDTree(pts).query_pairs(cfg.c_offset + cfg.c_tolerance, output_type="ndarray")
        if pairs.shape[0] == 0:
            return np.zeros((0, 3))
        d = np.linalg.norm(pts[pairs[:, 0]] - pts[pairs[:, 1]], axis=1)
        pairs = pairs[np.abs(d - cfg.c_offset) <= cfg.c_tolerance]
        if pairs.shape[0] == 0:
            return np.zeros((0, 3))
        if not both:  # only the unambiguous: exactly one end blinks
            pairs = pairs[blink[pairs[:, 0]] != blink[pairs[:, 1]]]
        # (R, C) readings: C is a blinking end
        rc = np.concatenate([pairs[blink[pairs[:, 1]]], pairs[blink[pairs[:, 0]]][:, ::-1]])
        if rc.shape[0] == 0:
            return np.zeros((0, 3))
        r, c = pts[rc[:, 0]], pts[rc[:, 1]]
        dc = (c - r) / np.linalg.norm(c - r, axis=1, keepdims=True)
        ahead = np.column_stack([dc[:, 1], -dc[:, 0]])  # R -> F
        centre = r + 0.5 * cfg.led_spacing * ahead
        theta = np.arctan2(ahead[:, 1], ahead[:, 0])
        tr = self.tracks
        others = [found[:, :2], tr.pos[tr.seen[: tr.capacity] & tr.alive]]
        others = np.concatenate(others)
        if others.shape[0]:
            near = np.linalg.norm(centre[:, None] - others[None], axis=2).min(axis=1)
            keep = near >= cfg.birth_clearance
            centre, theta = centre[keep], theta[keep]
        return np.column_stack([centre, theta])

    def _identified_now(self) -> np.ndarray:
        """(k, 2) m: positions of the robots detected in this frame on a track whose ID is
        locked and verified."""
        tr = self.tracks
        seen = tr.seen[: tr.capacity] & tr.alive
        pub = self.decoder.published()[: tr.capacity]
        return tr.pos[seen & pub]

    def _anonymous(self, used: np.ndarray) -> np.ndarray:
        """(a, 3) robot-shaped detections of this frame without a verified ID (TrackedPoses)."""
        tr, cfg = self.tracks, self.tracks.cfg
        seen = tr.seen[: tr.capacity] & tr.alive
        pub = self.decoder.published()[: tr.capacity]
        doubt = np.flatnonzero(seen & ~pub)
        rows = [np.column_stack([tr.pos[doubt], tr.theta[doubt]])]
        pairs = tr.pairs
        if len(pairs):
            free = (tr.pair_slot < 0) & ~pairs.hot_end & ~used[pairs.ends].any(axis=1)
            cand = np.flatnonzero(free)
            if cand.size:
                # C-confirmed pairs first; one per robot
                cand = cand[np.argsort(pairs.c_side[cand] == 0, kind="stable")]
                mid = pairs.mid[cand]
                r = cfg.birth_clearance
                d = np.linalg.norm(mid[:, None] - mid[None], axis=2)
                dup = np.tril(d < r, k=-1).any(axis=1)
                near = np.zeros(cand.size, dtype=bool)
                if seen.any():
                    dt = np.linalg.norm(mid[:, None] - tr.pos[seen][None], axis=2)
                    near = (dt < r).any(axis=1)
                cand = cand[~dup & ~near]
                theta = wrap_angle(pairs.axis[cand] + np.where(pairs.c_side[cand] == -1, np.pi, 0))
                rows.append(np.column_stack([pairs.mid[cand], theta]))
        return np.concatenate(rows)

    def _arena_cov(self, blobs: Any, which: np.ndarray) -> np.ndarray:
        """(m, 3) [xx, yy, xy] extents in m^2 of the blobs ``which`` (others 0): the pixel
        moments through the Jacobian of the pixel -> arena mapping at the image centre (the
        extent only sizes a hot spot's zone: the lens's change of scale does not matter)."""
        out = np.zeros((len(blobs), 3))
        sel = np.flatnonzero(which)
        if sel.size == 0:
            return out
        (a, b), (c, d) = self._jacobian
        # J S J^T for S = [[uu, uv], [uv, vv]], written out: one small product per blob
        M = np.array(
            [
                [a * a, b * b, 2 * a * b],
                [c * c, d * d, 2 * c * d],
                [a * c, b * d, a * d + b * c],
            ]
        )
        out[sel] = blobs.cov[sel] @ M.T
        return out

    def _to_arena(self, uv: np.ndarray) -> np.ndarray:
        if uv.shape[0] == 0:
            return np.zeros((0, 2))
        return self.to_arena_table.pixels_to_arena(uv)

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

    def _report(
        self, index: int, stamp: float, anonymous: np.ndarray | None = None
    ) -> TrackedPoses:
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
        if anonymous is None:
            anonymous = np.zeros((0, 3))
        return TrackedPoses(int(index), float(stamp), ids, poses, ages, valid, locked, anonymous)

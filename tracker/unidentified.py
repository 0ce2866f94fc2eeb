"""Unidentified robots remembered where they were seen (docs/architecture.md sections 5, 13).

A robot-shaped detection without a verified ID (``TrackedPoses.anonymous``) is a robot the
planner must avoid. But its R/F pair is not found in every frame: one of its LEDs may merge with
a reflection on the floor (a campaign episode had a robot standing still from the start with
its F LED 8 mm from a static hot spot; the pair was found in about one frame in seven, its ID
was never read, and the robot existed for the planner only in those frames -- a neighbour
drove into it). So a detection is *remembered*: it stays an obstacle at the pose where it was
last seen while its LEDs are still there, that is while some blob not on a learned hot spot lies
within ``reach`` of it that no track took (a track's blobs are its robot's, and a tracked robot
still undecoded is a detection of its own) and that blinked lately (the tracker passes only
those: C's code blinks, a reflection beside a robot picked up does not), and for ``hold``
seconds after the last such blob (a robot picked up takes its LEDs with it). A memory ends
early when an identified robot is detected within ``explained`` of it (the detection was that
robot, now known), and is replaced by a new detection within ``merge`` of it.

A robot seen by R and C alone (F merged with a reflection: no R/F pair at all) is found by the
tracker as an R-C pair of blobs, C blinking (``Tracker._r_and_c``), and remembered the same way.

The tracker also keeps the hot-spot learner off the LEDs of a robot remembered and not detected
(as it does for a robot off its track): a robot standing still is never learned as reflections.

Positions in arena metres, times in seconds; arrays vectorised over memories and blobs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class UnidentifiedConfig:
    """How long and where an unidentified robot is remembered (m, s)."""

    reach: float = 0.03  # its LEDs lie within this of its centre (<= 25 mm, and the error)
    # the hot-spot learner leaves blobs this close to a remembered robot alone: it stands
    # still, its LEDs within ~25 mm of where it was detected, plus the pose's error
    protect: float = 0.04
    hold: float = 1.0  # kept this long after the last blob within reach
    merge: float = 0.05  # a detection this close to a memory is the same robot
    # an identified robot detected this close to it is that robot: closer than a robot's
    # diameter (0.09 m for an e-puck) no other robot fits
    explained: float = 0.06
    max_memories: int = 1024  # the oldest are dropped beyond this

    def __post_init__(self) -> None:
        if not (self.reach > 0 and self.hold > 0 and self.merge > 0 and self.explained > 0):
            raise ValueError("reach, hold, merge and explained must be > 0")
        if self.protect < self.reach:
            raise ValueError("protect must be >= reach (the LEDs that hold a memory)")
        if self.max_memories < 1:
            raise ValueError("max_memories must be >= 1")


class UnidentifiedRobots:
    """Remembered unidentified robots (module docstring)."""

    def __init__(self, config: UnidentifiedConfig | None = None) -> None:
        self.cfg = config or UnidentifiedConfig()
        self.poses = np.zeros((0, 3))  # (r, 3) [x, y, theta] where each was last detected
        self.detected = np.zeros(0)  # (r,) s: stamp of its last detection
        self.lit = np.zeros(0)  # (r,) s: stamp of the last frame with a blob within reach
        self.remembered = 0  # memory-frames reported without a detection, in all
        self.stamp = -np.inf  # s: the last frame's

    def __len__(self) -> int:
        return int(self.poses.shape[0])

    def near(self, xy: np.ndarray) -> np.ndarray:
        """(m,) bool: points ``xy`` (m, 2) m within ``protect`` m of a robot that was remembered,
        not detected, in the last frame (a detected one's LEDs are its track's or its pair's,
        which the hot-spot learner already leaves alone; protecting those too kept a reflection
        beside a robot's path from being learned while the robot, its ID in doubt because of
        that reflection, was a detection: a loop)."""
        if len(self) == 0 or xy.shape[0] == 0:
            return np.zeros(xy.shape[0], dtype=bool)
        at = self.poses[self.detected < self.stamp, :2]
        if at.shape[0] == 0:
            return np.zeros(xy.shape[0], dtype=bool)
        d = np.linalg.norm(xy[:, None, :] - at[None, :, :], axis=2)
        return d.min(axis=1) < self.cfg.protect

    def update(
        self,
        stamp: float,
        detections: np.ndarray,
        blobs: np.ndarray,
        identified: np.ndarray,
    ) -> np.ndarray:
        """One frame at ``stamp`` s. ``detections`` (a, 3) this frame's robot-shaped
        detections without an ID, ``blobs`` (m, 2) m this frame's blobs not on learned hot
        spots that no track took, ``identified`` (k, 2) m positions of identified robots
        detected in this frame.
        Returns (a + r, 3): the detections, then the remembered robots not detected now."""
        cfg = self.cfg
        self.stamp = stamp
        keep = np.ones(len(self), dtype=bool)
        if len(self) and detections.shape[0]:
            d = np.linalg.norm(self.poses[:, None, :2] - detections[None, :, :2], axis=2)
            keep &= d.min(axis=1) >= cfg.merge  # a new detection replaces it
        if len(self) and identified.shape[0]:
            d = np.linalg.norm(self.poses[:, None, :2] - identified[None, :, :2], axis=2)
            keep &= d.min(axis=1) >= cfg.explained
        if len(self) and blobs.shape[0]:
            d = np.linalg.norm(self.poses[:, None, :2] - blobs[None, :, :], axis=2)
            self.lit[d.min(axis=1) < cfg.reach] = stamp
        keep &= stamp - self.lit <= cfg.hold
        old_poses = self.poses[keep]
        self.poses = np.concatenate([detections[:, :3], old_poses])
        self.detected = np.concatenate([np.full(detections.shape[0], stamp), self.detected[keep]])
        self.lit = np.concatenate([np.full(detections.shape[0], stamp), self.lit[keep]])
        if len(self) > cfg.max_memories:
            order = np.argsort(-self.detected, kind="stable")[: cfg.max_memories]
            order.sort()
            self.poses, self.detected, self.lit = (
                self.poses[order],
                self.detected[order],
                self.lit[order],
            )
        self.remembered += int(old_poses.shape[0])
        return self.poses.copy()

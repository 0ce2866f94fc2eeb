"""The tracker node: camera frames in, identified poses out (one PosesMsg per frame), and the
robot-shaped detections without a locked ID as obstacles (one ObstaclesMsg per frame)."""

from __future__ import annotations

import time

import numpy as np

from swarmstage.messages import FrameMsg, ObstaclesMsg, PosesMsg
from swarmstage.node import Node
from tracker.frames import Frame
from tracker.tracker import Tracker


class TrackerNode:
    """Runs ``tracker`` on every frame of ``camera/frame`` and publishes ``obstacles``, then
    ``poses``.

    Only fleet robots whose ID has been locked at least once are published (tracks still
    decoding their ID have no id to give); ``valid`` and ``locked`` go in the flags. Every
    robot-shaped detection of the frame without a verified ID (``TrackedPoses.anonymous``: a
    robot just put down, a track whose ID is in doubt) goes out at once on ``obstacles`` as a
    disk of ``robot_radius`` (m) at rest, stamped with the frame's stamp; a frame without any
    gives an empty message, so the planner always holds this frame's obstacles. The obstacles
    go out before the poses of the same frame: the planner, which answers a lockstep tick on
    the poses (swarmstage.lockstep.TickGate), has that frame's obstacles by then (one session,
    one link, in order; it also checks the stamps).
    ``lockstep``: take every frame in order (the blink code needs every sample); on the lab PC
    the node keeps only the newest frame when it falls behind (a missed frame is an erasure).
    """

    def __init__(
        self, node: Node, tracker: Tracker, *, lockstep: bool = True, robot_radius: float = 0.045
    ) -> None:
        if not robot_radius > 0:
            raise ValueError(f"robot_radius must be > 0 m, got {robot_radius}")
        self.node = node
        self.tracker = tracker
        self.robot_radius = float(robot_radius)
        self.obstacles = 0  # anonymous detections published, in all
        self.frame_ms = 0.0
        self.frames = 0
        self.repeats = 0  # repeated frames (same index and stamp) not tracked again
        self.last_frame = -1
        self.last_stamp = float("nan")
        node.subscribe(node.keys.frame, FrameMsg, self.on_frame, latest_only=not lockstep)
        node.advertise(node.keys.anonymous)
        node.advertise(node.keys.poses)

    def on_frame(self, msg: FrameMsg) -> None:
        if msg.frame == self.last_frame and msg.stamp == self.last_stamp:
            # the simulator repeats its first frame until every node answers (its warm-up):
            # one frame, tracked once
            self.repeats += 1
            return
        self.last_frame, self.last_stamp = msg.frame, msg.stamp
        t0 = time.perf_counter()
        out = self.tracker.process(Frame(msg.frame, msg.stamp, msg.image))
        self.frame_ms = (time.perf_counter() - t0) * 1e3
        self.frames += 1
        obstacles = obstacles_message(out, self.robot_radius)
        self.obstacles += len(obstacles)
        self.node.publish(self.node.keys.anonymous, obstacles)
        self.node.publish(self.node.keys.poses, poses_message(out))


def poses_message(out) -> PosesMsg:
    """A TrackedPoses as the bus message: rows with a fleet id only."""
    keep = np.asarray(out.ids) >= 0
    return PosesMsg(
        frame=int(out.frame),
        stamp=float(out.stamp),
        ids=np.asarray(out.ids)[keep].astype(np.int64),
        poses=np.asarray(out.poses)[keep],
        age=np.asarray(out.age)[keep],
        valid=np.asarray(out.valid)[keep],
        locked=np.asarray(out.locked)[keep],
    )


def obstacles_message(out, robot_radius: float) -> ObstaclesMsg:
    """A TrackedPoses' anonymous detections (k, 3) as disks of ``robot_radius`` m at rest
    (velocity 0: a robot without an ID gets no command), ids 0..k-1 in the frame's order,
    stamped with the frame's stamp."""
    anonymous = np.asarray(out.anonymous, np.float64).reshape(-1, 3)
    k = anonymous.shape[0]
    return ObstaclesMsg(
        stamp=float(out.stamp),
        ids=np.arange(k),
        positions=anonymous[:, :2],
        velocities=np.zeros((k, 2)),
        radii=np.full(k, robot_radius),
    )

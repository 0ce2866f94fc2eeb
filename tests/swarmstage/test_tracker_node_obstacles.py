"""The tracker node on a real (loopback) zenoh bus, realistic camera frames: a robot put down
among identified ones is published on the obstacles key in the very frame it appears, as a
disk of the robot radius at rest, stamped with the frame's stamp; identified robots are not."""

from __future__ import annotations

import time

import numpy as np

from simrobots.camera import SimCamera
from simrobots.camera_effects import realistic
from swarmstage.bus import keys, loopback_endpoint, open_session
from swarmstage.config import load_arena, load_bus
from swarmstage.messages import FrameMsg, ObstaclesMsg, PosesMsg
from swarmstage.node import Node
from swarmstage.nodes.tracker_node import TrackerNode
from swarmstage.stack import fleet_for, make_tracker

PUT_DOWN = 90  # the frame the third robot appears in (3 s at 30 fps)
FRAMES = 100


def test_put_down_robot_is_an_obstacle_in_its_first_frame(epuck):
    fleet = fleet_for(3)
    arena = load_arena()
    profile = realistic()
    camera = SimCamera.from_config(arena.camera, fleet, profile=profile, seed=3)
    tracker = make_tracker(fleet, arena, exposure=profile.exposure_s)
    poses = np.array([[-0.3, 0.2, 0.3], [0.25, -0.2, 2.0], [0.1, 0.35, -1.0]])
    endpoint = loopback_endpoint()
    bus = load_bus()
    got_obstacles: list[ObstaclesMsg] = []
    got_poses: list[PosesMsg] = []
    stamps: dict[int, float] = {}
    with (
        open_session(bus, "listen", endpoint) as sim_session,
        open_session(bus, "connect", endpoint) as tracker_session,
    ):
        k = keys("unit")
        sim = Node("sim", sim_session, k)
        sim.subscribe(k.anonymous, ObstaclesMsg, got_obstacles.append)
        sim.subscribe(k.poses, PosesMsg, got_poses.append)
        sim.advertise(k.frame, drop_when_congested=False)
        node = Node("tracker", tracker_session, k)
        core = TrackerNode(node, tracker, robot_radius=epuck.radius)
        assert sim.wait_matched(k.frame, 10.0)
        for i in range(FRAMES):
            t = i / 30.0
            now = poses.copy()
            if i < PUT_DOWN:
                now[2] = np.nan  # not on the arena yet
            frame = camera.capture(now, t, i)
            if frame is None:
                continue  # a dropped frame (the realistic camera's bursts)
            stamps[i] = frame.stamp
            sim.publish(k.frame, FrameMsg(frame.index, frame.stamp, frame.image))
            node.spin_until(lambda i=i: core.last_frame == i, 10.0)
            want = len(stamps)
            sim.spin_until(lambda want=want: len(got_poses) >= want, 10.0)
        sim.spin_until(lambda: len(got_obstacles) >= len(stamps), 10.0)
        node.close()
        sim.close()
    # one obstacles message per frame, stamped with the frame's stamp, before its poses
    assert [m.stamp for m in got_obstacles] == [m.stamp for m in got_poses]
    assert [m.stamp for m in got_poses] == list(stamps.values())
    by_stamp = {m.stamp: m for m in got_obstacles}
    first = PUT_DOWN if PUT_DOWN in stamps else min(i for i in stamps if i > PUT_DOWN)
    msg = by_stamp[stamps[first]]
    d = np.linalg.norm(msg.positions - poses[2, :2], axis=1)
    assert d.size and d.min() < 0.005, (msg.positions, poses[2])
    j = int(np.argmin(d))
    assert np.isclose(msg.radii[j], epuck.radius, rtol=1e-6)  # f32 on the wire
    assert np.all(msg.velocities[j] == 0.0)
    # the put-down robot has no ID yet: not among the locked poses of that frame
    pose_msg = next(m for m in got_poses if m.stamp == stamps[first])
    assert 3 not in pose_msg.ids[pose_msg.locked].tolist()
    # the robots identified by then are no obstacles (the planner drives them)
    locked = pose_msg.ids[pose_msg.locked]
    assert locked.size >= 1, "no robot identified after 3 s of realistic frames"
    for rid in locked.tolist():
        true = poses[rid - 1, :2]
        assert np.all(np.linalg.norm(msg.positions - true, axis=1) > epuck.radius)
    assert core.obstacles >= 1
    time.sleep(0)  # sessions closed in order

"""The camera node: a recording paced at its own intervals, bad frames skipped, loops, a live
source's stamps and sizes (a video file stands in for the device)."""

from __future__ import annotations

import threading
import time

import cv2
import numpy as np

from simrobots.recording import write_recording
from swarmstage.bus import free_port, keys, loopback_endpoint, open_session
from swarmstage.config import BusConfig
from swarmstage.messages import FrameMsg
from swarmstage.node import Node
from tests.swarmstage.recordings import noise_recording
from tracker.frames import Frame, RecordingSource, png_name


def _collect(bus: BusConfig, endpoint: str, k, build, run_for: float):
    """Run a CameraNode on a listening session; collect the frames another session gets."""
    got: list[FrameMsg] = []
    with open_session(bus, "listen", endpoint) as s1, open_session(bus, "connect", endpoint) as s2:
        sub = s2.declare_subscriber(k.frame, lambda smp: got.append(FrameMsg.decode(
            smp.payload.to_bytes())))  # fmt: skip
        node = Node("camera", s1, k)
        assert node.wait_matched(k.frame, 5.0)
        cam = build(node)
        stop = threading.Event()
        t = threading.Thread(target=cam.run, args=(stop,))
        t0 = time.monotonic()
        t.start()
        t.join(run_for)
        stop.set()
        t.join(5)
        time.sleep(0.1)
        sub.undeclare()
        node.close()
    return cam, got, t0


def test_camera_node_paces_a_recording_and_skips_bad_frames(tmp_path):
    from swarmstage.nodes.camera_node import CameraNode

    rec = noise_recording(tmp_path / "rec")
    (rec / png_name(3)).write_bytes(b"not a png")  # unreadable: the source skips it
    cv2.imwrite(str(rec / png_name(5)), np.zeros((10, 10), np.uint8))  # wrong size
    bus, endpoint, k = BusConfig(), loopback_endpoint(free_port()), keys("labtest")

    def build(node):
        cam = CameraNode(node, RecordingSource(rec), width=64, height=48)
        # frames the node itself refuses (a live camera's driver can hand these): not published
        assert not cam.publish(Frame(90, 1.0, np.zeros((48, 64, 3), np.uint8)))  # colour
        assert not cam.publish(Frame(91, 1.0, np.zeros((48, 63), np.uint8)))  # wrong size
        assert not cam.publish(Frame(92, 1.0, np.zeros((48, 64), np.float32)))  # not uint8
        return cam

    cam, got, t0 = _collect(bus, endpoint, k, build, 5.0)
    assert cam.ended.is_set()
    assert [m.frame for m in got] == [0, 1, 2, 4, 6, 7, 8, 9]
    assert cam.published == 8 and cam.bad == 3 and cam.source.skipped == 2
    stamps = np.array([m.stamp for m in got])
    # monotonic clock, the recording's own intervals (20 fps) exactly
    assert t0 - 0.5 < stamps[0] < t0 + 1.0
    np.testing.assert_allclose(np.diff(stamps), np.diff([0, 1, 2, 4, 6, 7, 8, 9]) / 20.0, atol=1e-9)
    assert stamps[-1] <= time.monotonic()


def test_camera_node_loops_a_recording(tmp_path):
    from swarmstage.nodes.camera_node import CameraNode

    rec = noise_recording(tmp_path / "rec", n=4)
    bus, endpoint, k = BusConfig(), loopback_endpoint(free_port()), keys("labtest")

    def build(node):
        return CameraNode(node, RecordingSource(rec), width=64, height=48, loop=True)

    cam, got, _ = _collect(bus, endpoint, k, build, 0.9)
    frames = np.array([m.frame for m in got])
    # in order; a frame missing is one the player dropped as late (a loaded machine: the
    # player drops overdue frames as a live camera would, and counts them)
    assert cam.loops >= 3 and frames[0] == 0 and np.all(np.diff(frames) >= 1)
    assert int(frames[-1]) + 1 - frames.size <= cam.late, (frames, cam.late)
    # stamps on the recording's 20 Hz clock, looping on: 0.05 s per frame index
    np.testing.assert_allclose(
        [m.stamp - got[0].stamp for m in got], 0.05 * (frames - frames[0]), atol=1e-9
    )
    # the loop repeats the recording's 4 images
    by_index = {}
    for m in got:
        ref = by_index.setdefault(m.frame % 4, m.image)
        assert np.array_equal(m.image, ref), m.frame
    assert len(by_index) >= 3


def test_camera_node_live_source_stamps_and_sizes(tmp_path):
    """A LiveCameraSource (cv2.VideoCapture; a video file stands in for the device): the
    grabber's monotonic stamps go out; a camera of the wrong size delivers nothing."""
    from swarmstage.nodes.camera_node import CameraNode
    from tracker.frames import LiveCameraSource

    rng = np.random.default_rng(1)
    frames = [Frame(k, k / 30.0, rng.integers(0, 255, (48, 64), dtype=np.uint8)) for k in range(8)]
    video = write_recording(tmp_path / "cam.mkv", frames, video=True)
    bus, endpoint, k = BusConfig(), loopback_endpoint(free_port()), keys("labtest")

    def build(node):
        return CameraNode(
            node, LiveCameraSource(str(video), width=64, height=48, fps=30), width=64, height=48
        )

    cam, got, t0 = _collect(bus, endpoint, k, build, 5.0)
    assert cam.ended.is_set() and cam.published == len(got) >= 1
    stamps = np.array([m.stamp for m in got])
    assert np.all(np.diff(stamps) > 0) and t0 - 0.5 < stamps[0] <= stamps[-1] <= time.monotonic()
    assert all(np.array_equal(m.image, frames[m.frame].image) for m in got)

    def build_wrong(node):
        return CameraNode(
            node, LiveCameraSource(str(video), width=640, height=480, fps=30), width=640, height=480
        )

    cam, got, _ = _collect(bus, loopback_endpoint(free_port()), k, build_wrong, 5.0)
    assert got == [] and cam.source.skipped == 8


def test_a_recording_player_that_fell_behind_catches_up_without_decoding(tmp_path, monkeypatch):
    """A stall (a loaded machine) makes the frames due meanwhile late: they are dropped before
    they are decoded, so the next frame goes out on time instead of every later one being late."""
    import tracker.frames as frames_module
    from swarmstage.nodes.camera_node import CameraNode

    rec = noise_recording(tmp_path / "rec", n=60)  # 3 s at 20 fps
    decoded: list[str] = []
    imread = cv2.imread
    monkeypatch.setattr(
        frames_module.cv2, "imread", lambda f, *a: decoded.append(f) or imread(f, *a)
    )
    bus, k = BusConfig(), keys("labtest")
    with open_session(bus, "listen", loopback_endpoint(free_port())) as session:
        node = Node("camera", session, k)
        cam = CameraNode(node, RecordingSource(rec), width=64, height=48, max_lag=0.1)
        stop = threading.Event()
        out = []
        for frame in cam.frames(stop):
            out.append((frame.index, frame.stamp, time.monotonic()))
            if frame.index == 0:
                time.sleep(1.0)  # frames 1..~18 fall due meanwhile
            if len(out) == 6:
                break
        node.close()
    first_after = out[1]
    assert first_after[0] >= 15, out  # the stalled second's frames were passed over
    assert cam.late == first_after[0] - 1
    assert len(decoded) == len(out)  # only the frames that went out were decoded
    for index, due, sent in out[1:]:
        assert sent - due < 0.5, (index, sent - due)  # on time again (up to a loaded wait)

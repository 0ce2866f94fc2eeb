"""A full lab run on an emulated Basler camera: `swarmstage run --config` with ``[camera] source
= "pylon:0815-0000"`` serving a recording of the fleet standing on a ring through the pylon SDK's
camera emulator, the radio to the robots' firmware over a pty (tests/swarmstage/backends/
test_lab_backend.py). Every robot is locked and the show drives them; when the camera stops
delivering frames (its trigger switched on under the running source: no frame comes, the source
reopens it with back-off) every robot is stopped and stays stopped, the run goes on, and when
frames come again the reconnect and the longest gap are in the summary."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest

from simrobots.camera import SimCamera
from simrobots.recording import write_recording
from swarmstage.backends.lab import LabRun
from swarmstage.bus import free_port
from swarmstage.config import load_arena, load_fleet
from swarmstage.lab_config import load_lab
from tests.swarmstage.backends.test_lab_backend import (  # noqa: F401 - robots: the fixture
    FRAMES,
    ROOT,
    Robots,
    _until,
    _why,
    halted,
    moving,
    robots,
)
from tests.tracker.camera_recordings import EMULATOR
from tracker.frames import Frame

# Half the default pace, so that the emulator, the camera node and the tracker keep up on a
# loaded 2-core machine: the fleet's codes at 7.5 bit/s, the camera at 15 fps (two frames per
# bit, as at the default 15 bit/s and 30 fps); 48 frames = two code cycles, looping seamlessly.
FPS = 15.0
BIT = 2 / FPS


@pytest.fixture(scope="module")
def ring(tmp_path_factory):
    """(folder with fleet.toml, arena.toml and the recording ``rec``)."""
    d = tmp_path_factory.mktemp("labcam")
    fleet = (ROOT / "config/fleet.toml").read_text()
    fleet = re.sub(r"bit_period = [0-9.]+", f"bit_period = {BIT!r}", fleet)
    (d / "fleet.toml").write_text(fleet)
    arena = (ROOT / "config/arena.toml").read_text().replace("fps = 30", f"fps = {int(FPS)}")
    (d / "arena.toml").write_text(arena)
    f, a = load_fleet(d / "fleet.toml"), load_arena(d / "arena.toml")
    assert f.bit_period == BIT and a.camera.fps == FPS
    n = len(f.robots)
    ang = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    poses = np.stack([0.55 * np.cos(ang), 0.55 * np.sin(ang), ang + 1.0], axis=1)
    cam = SimCamera.from_config(a.camera, f, seed=3, drift=np.zeros(n), noise_sigma=1.0)
    write_recording(
        d / "rec", [Frame(k, k / FPS, cam.render(poses, k / FPS)) for k in range(FRAMES)]
    )
    return d


def test_lab_run_on_the_emulated_camera_stops_the_robots_when_frames_stop(
    ring,
    robots: Robots,  # noqa: F811 - the fixture
    tmp_path,
    capsys,
):
    (tmp_path / "bus.toml").write_text(f'[bus]\nlisten = "tcp/127.0.0.1:{free_port()}"\n')
    lab_file = tmp_path / "lab.toml"
    lab_file.write_text(
        f'[lab]\nbus = "bus.toml"\nshow = "paper"\nseed = 1\npose_timeout = 1.5\n'
        f'fleet = "{ring / "fleet.toml"}"\narena = "{ring / "arena.toml"}"\n'
        f'[camera]\nsource = "{EMULATOR}"\nemulator_images = "{ring / "rec"}"\n'
        f"frame_rate = {FPS}\n"
        f'[radio]\nport = "{robots.port}"\n'
    )
    cfg = load_lab(lab_file)
    # a device, but it plays a recording: the planner's failure rule stays off (the recorded
    # robots do not follow the commands)
    assert not cfg.live and cfg.camera.emulator_images == str(ring / "rec")
    lab = LabRun(cfg)
    lab.start(timeout=240.0)  # the planner primes every step of the show first
    try:
        source = lab.threads["camera"].core.source
        assert source.is_emulator and source.applied["frame_rate"] == FPS
        # every robot locked: the show starts and the wheels turn
        started = robots.wait(moving, 120.0)
        tracker = lab.threads["tracker"].core
        assert started is not None, (
            f"the show never started: {_why(lab)}; camera {lab.threads['camera'].core.stats()};"
            f" tracker locked {tracker.tracker.counters}"
        )
        planner = lab.threads["planner"].core
        assert _until(lambda: planner.ever_locked.all(), 60.0), planner.ever_locked
        assert robots.wait(moving, 30.0) is not None
        # the camera goes quiet under the running source: no frame comes
        cam = source.camera
        cam.TriggerSelector.Value = "FrameStart"
        cam.TriggerSource.Value = "Software"
        cam.TriggerMode.Value = "On"
        t_quiet = time.monotonic()
        ticks0, held0 = planner.ticks, planner.held + lab.stats.stale_ticks
        # stopped (by the stale-pose rule, or by the firmware's watchdog when no command comes)
        t_halt = robots.wait(halted, cfg.pose_timeout + 0.5)
        assert t_halt is not None, "the robots kept moving without frames"
        halted_after = t_halt - t_quiet
        # and kept stopped until the source has reopened the camera (no frame for its timeout;
        # the SDK's default configuration turns the trigger off again: frames come back)
        while not source.resumed_at and time.monotonic() - t_quiet < 20.0:
            assert halted(robots.wheels()), "a robot moved without frames"
            time.sleep(0.01)
        assert source.resumed_at, f"no reconnect: {source.stats()}"
        first = source.resumed_at[0]
        t_back = next(t for i, t in source.arrivals if i == first)
        ticks, held = planner.ticks - ticks0, planner.held + lab.stats.stale_ticks - held0
        for a, h in robots.history(t_halt).items():
            h = h[h[:, 0] < t_back]
            assert np.all(h[:, 1:] == 0), f"robot {a} commanded to move without frames"
        assert lab.run.failure(ended_ok=("camera",)) is None  # the run goes on
        assert robots.wait(moving, 30.0) is not None, "the robots never moved again"
        moved_after = time.monotonic() - t_back
    finally:
        lab.shutdown("test")
    s = lab.result().summary()
    cam_stats = s["camera"]
    with capsys.disabled():
        print(
            f"\n[lab pylon] every robot locked; frames stopped: every robot halted after "
            f"{1e3 * halted_after:.0f} ms and stayed halted until the camera was reopened "
            f"({t_back - t_quiet:.2f} s without frames; {ticks} planner ticks, {held} robot-ticks "
            f"held); moving again {moved_after:.2f} s later; "
            f"camera summary: {cam_stats}"
        )
    assert cam_stats["reconnects"] >= 1 and cam_stats["longest_gap_s"] >= 1.0
    # frames after the reopen are shown by the robots moving again; how many the emulator
    # delivered in the run's wall time depends on the machine's load, so it is not asserted
    assert cam_stats["stamps"] == "counter" and cam_stats["published"] > 0
    assert s["contacts"] == 0 and lab.stats.all_stop_sent

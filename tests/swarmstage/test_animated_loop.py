"""An animated step in the loop (docs/architecture.md section 12): 20 robots tracking goals that
move at up to 0.5 vmax, measured from the trace; ``swarmstage sim --video``."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from planner.show import Show
from swarmstage.backends.sim import run_full
from swarmstage.bus import loopback_endpoint
from swarmstage.cli import main
from swarmstage.ideal_loop import run_ideal
from swarmstage.shows import load_show
from swarmstage.simulation import SimOptions

# a ring (0.3..0.55 m) turned by 1.4 rad in 12 s: its rim at 0.064 m/s, just under 0.5 vmax
SPIN = """
name = "spin"
robots = 20
[[step]]
name = "turning ring"
hold = 0.5
duration = 12.0
  [[step.pattern]]
  shape = "ring"
  center = [0.0, 0.0]
  r_inner = 0.3
  r_outer = 0.55
  color = [255, 200, 0]
  pivot = [0.0, 0.0]
  [[step.pattern.key]]
  t = 0.0
  [[step.pattern.key]]
  t = 12.0
  rotate = 1.4
"""


@pytest.fixture(scope="module")
def spin(tmp_path_factory):
    f = tmp_path_factory.mktemp("spin") / "spin.toml"
    f.write_text(SPIN)
    return f


def _check_tracking(result, epuck):
    assert result.completed and result.contacts == 0
    (fig,) = result.extra["animated"]
    assert fig["name"] == "turning ring"
    assert fig["anim_time"] == pytest.approx(12.0, abs=0.11)
    anim = result.trace["anim"]
    live = np.isfinite(anim)
    assert 115 <= live.sum() <= 122 and np.nanmax(anim) == pytest.approx(12.0)
    # the goals really moved: the fastest goal near 0.5 vmax
    goal = result.trace["goal"][live]
    speed = np.linalg.norm(np.diff(goal, axis=0), axis=2) / epuck.control_period
    assert 0.055 < np.nanmax(speed) <= 0.5 * epuck.max_speed + 1e-9
    assert fig["tracking_rms"] <= 0.020 and fig["tracking_max"] <= 0.080, fig
    assert fig["contacts"] == 0
    assert fig["goal_changes_max"] <= math.ceil(fig["anim_time"] / 10.0), fig
    return fig


def test_ideal_loop_tracks_a_turning_ring(epuck, spin):
    show = load_show(spin, robots=20)
    result = run_ideal(epuck, show, 20, SimOptions(seed=1))
    fig = _check_tracking(result, epuck)
    # well inside the 20 mm (11.6 mm with the smooth turns of docs/control.md)
    assert fig["tracking_rms"] < 0.015


@pytest.mark.slow
def test_full_loop_tracks_a_turning_ring(epuck, spin):
    show = load_show(spin, robots=20)
    result = run_full(epuck, show, 20, SimOptions(seed=1), endpoint=loopback_endpoint())
    _check_tracking(result, epuck)
    assert result.extra["lockstep"]["missed"] == 0


def test_sim_video_writes_a_readable_file(tmp_path, spin):
    import cv2

    video, summary = tmp_path / "a.mp4", tmp_path / "s.json"
    args = ["sim", "--show", str(spin), "--robots", "6", "--loop", "ideal", "--duration", "8"]
    code = main(args + ["--video", str(video), "--summary", str(summary), "--quiet"])
    assert code == 1  # cut short by --duration
    ticks = json.loads(summary.read_text())["ticks"]
    cap = cv2.VideoCapture(str(video))
    assert cap.isOpened()
    frames, first = 0, None
    while True:
        ok, img = cap.read()
        if not ok:
            break
        first = img if first is None else first
        frames += 1
    cap.release()
    assert frames == ticks == 80
    assert first.shape[0] > 400 and first.shape[1] > 400
    # robots are drawn in their LED colour: the ring's yellow (BGR ~ (0, 200, 255)) shows
    yellow = (first[:, :, 2] > 200) & (first[:, :, 1] > 150) & (first[:, :, 0] < 80)
    assert yellow.sum() > 50


def test_video_frames_show_obstacles_and_intruders():
    """A pillar and a wall from the trace's ``obstacles`` and an intruder from ``intruder`` are
    drawn as dark shapes with a light edge, where they are, and the intruder only while present."""
    from swarmstage.video import render_frames

    half = np.array([0.75, 0.75])
    pillar = np.array([[0.1, -0.1], [0.3, -0.1], [0.3, 0.1], [0.1, 0.1]])
    wall = np.array([[-0.5, -0.6], [-0.5, 0.6]])
    t = np.array([0.0, 0.1])
    trace = {
        "t": t,
        "pose": np.full((2, 0, 3), np.nan),
        "goal": np.zeros((2, 0, 2)),
        "step": np.array([-1, -1]),
        "radius": np.zeros(0),
        "obstacles": np.array([pillar, wall], dtype=object),
        "intruder": np.array([[[-0.2, 0.4, 0.1]], [[np.nan, np.nan, np.nan]]]),
    }
    show = Show("empty", 0, ())
    frames = list(render_frames(trace, show, half, size=600))
    assert len(frames) == 2

    def at(img, xy):  # the pixel of an arena point (the canvas maps +y up)
        from swarmstage.video import _Canvas

        c = _Canvas(half, 600).px([xy])[0]
        return img[c[1], c[0]]

    floor = at(frames[0], [-0.3, -0.4])
    inside = at(frames[0], [0.2, 0.0])
    assert tuple(inside) == (70, 70, 70) and tuple(floor) == (25, 25, 25)
    assert at(frames[0], [-0.5, 0.0]).min() >= 150  # the wall, a light thick line
    assert tuple(at(frames[0], [-0.2, 0.4])) == (70, 70, 70)  # the intruder at tick 0
    assert tuple(at(frames[1], [-0.2, 0.4])) == (25, 25, 25)  # gone at tick 1

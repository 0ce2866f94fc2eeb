"""The 1 s loss rule in the full loop (docs/architecture.md section 13): a robot whose LEDs are
hidden from the camera for 3 s (ideal camera, 4 robots) keeps its goal, stopped, for its first
second out of view, then loses it (the goals are regenerated for the others) and stays an
obstacle where it stopped; seen again, its ID locked, it is back in the pattern. The figures are
the run's trace (the measurement listener's, one row per tick) and the simulator's referee."""

from __future__ import annotations

import numpy as np
import pytest

from planner.failures import SEARCH_REST, FailureRule
from simrobots.camera import Occlusion
from swarmstage.backends.sim import run_full
from swarmstage.bus import loopback_endpoint
from swarmstage.shows import load_show
from swarmstage.simulation import SimOptions

HOLD = """
name = "hold"
robots = 4

[[step]]
name = "block"
hold = 30
[[step.pattern]]
shape = "rectangle"
center = [0.0, 0.0]
size = [0.3, 0.3]
color = [255, 0, 0]
"""

HIDDEN = (3.0, 6.0)  # s: robot id 2 (fleet row 1) out of the camera's view
ROW = 1


@pytest.mark.slow
def test_full_loop_robot_out_of_view_loses_its_goal_after_one_second(epuck, tmp_path):
    path = tmp_path / "hold.toml"
    path.write_text(HOLD)
    show = load_show(path, robots=4)
    seen = {}

    def hook(ctx, tick: int, t: float) -> None:
        if not seen:
            seen["ctx"] = ctx
            ctx.sim.camera.occlusions = (Occlusion(ROW, *HIDDEN),)

    options = SimOptions(seed=3, camera="ideal", duration=9.0)
    result = run_full(epuck, show, 4, options, endpoint=loopback_endpoint(), on_tick=hook)
    assert result.contacts == 0
    tr = result.trace
    t, goal, pose, cmd = tr["t"], tr["goal"][:, ROW, 0], tr["pose"][:, ROW], tr["cmd"][:, ROW]
    has = np.isfinite(goal)
    t0, t1 = HIDDEN
    # kept for at least 1 s after the last frame that saw it (<= 1 frame period before t0)
    assert has[(t >= t0) & (t <= t0 + 1.0 - 1 / 30 - 1e-6)].all()
    # dropped by 1 s + one frame period + one tick (the tick that follows it), then held off
    dropped = float(t[(t >= t0) & ~has][0])
    assert t0 + 1.0 - 1 / 30 < dropped <= t0 + 1.0 + 0.1 + 1e-6, dropped
    assert not has[(t >= dropped) & (t < t1)].any()
    # the three others keep goals from the regenerated set (the show goes on)
    others = np.delete(np.arange(4), ROW)
    assert np.isfinite(tr["goal"][(t >= dropped) & (t < t1)][:, others, 0]).all()
    # stopped while out of view (0.25 s stale + the radio's tick): where it stood; from 1 s
    # after its goal was dropped it is searched for, turning on the spot (planner.failures)
    out = (t >= t0 + 0.5) & (t < t1)
    assert np.all(cmd[out, 0] == 0.0)
    # (lost for lost_goal_after + SEARCH_REST: the drop came up to a tick after the 1 s)
    searching = out & (t >= dropped + SEARCH_REST - 0.1 - 1e-6)
    assert np.all(cmd[out & ~searching, 1] == 0.0)
    assert set(np.unique(cmd[searching, 1])) == {0.0, FailureRule().probe_rate}
    assert np.ptp(pose[out, :2], axis=0).max() < 1e-3
    # back: ID locked again, a goal again before the run ends, driving to it
    back = float(t[(t >= t1) & has][0])
    assert back < t[-1] and np.isfinite(goal[t >= back]).all()
    planner = seen["ctx"].run.threads["planner"].core
    # the planner node's own record: one drop (on the tick the trace shows), one return
    assert [(pytest.approx(dropped), ROW)] == planner.loss.dropped
    assert [r for _, r in planner.loss.rejoined] == [ROW]
    # and the run's summary says so (its safety section)
    safety = result.extra["safety"]
    assert safety["goals_dropped_lost"] == 1 and safety["goals_rejoined"] == 1, safety

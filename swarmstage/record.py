"""A rerun recording of an ideal-loop run, from its ground-truth trace (the full loop records
live through the monitor node instead)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from swarmstage.messages import GoalsMsg, PosesMsg
from swarmstage.monitor import Monitor, min_separation, open_recording
from swarmstage.nodes.planner_node import pattern_outline
from swarmstage.shows import LoadedShow


def record_trace(path: str | Path, trace: dict[str, np.ndarray], show: LoadedShow) -> None:
    """Log every control tick of ``trace`` (the layout of docs/architecture.md section 9) to the
    .rrd ``path``:
    robots, headings, trails, goals with assignment lines, the step's pattern outlines,
    minimum separation and step changes as events."""
    from swarmstage.messages import PatternsMsg

    rec, _ = open_recording(record=path)
    monitor = Monitor(
        rec,
        arena_size=tuple(show.arena.size),
        robot_radius=float(trace["radius"][0]),
        obstacles=show.show.obstacle_polygons,
    )
    ids = trace["id"].astype(np.int64)
    n = ids.shape[0]
    step_prev = None
    for k, t in enumerate(trace["t"]):
        monitor.set_time(tick=k, time=float(t))
        step = int(trace["step"][k])
        if step != step_prev and 0 <= step < len(show.show.steps):
            outlines = tuple(pattern_outline(p) for p in show.show.steps[step].patterns)
            monitor.log_patterns(PatternsMsg(k, step, outlines))
            monitor.log_event(f"step {step}: {show.show.steps[step].name}")
        step_prev = step
        pose = trace["pose"][k]
        alive = trace["alive"][k]
        monitor.log_poses(
            PosesMsg(k, float(t), ids, pose, np.zeros(n), np.ones(n, bool), alive.copy()),
            radii=trace["radius"],
        )
        goal = trace["goal"][k]
        has = np.all(np.isfinite(goal), axis=1)
        assignment = np.where(has, np.cumsum(has) - 1, -1)
        colors = np.full((int(has.sum()), 3), 200, np.uint8)
        monitor.log_goals(
            GoalsMsg(
                k,
                float(t),
                max(step, -1),
                goal[has],
                colors,
                np.zeros(int(has.sum())),
                ids,
                assignment,
            )
        )
        monitor.log_min_separation(min_separation(pose[:, :2]))
    monitor.close()

"""The measurement listener: the figures of a run (swarmstage.measure) from what is on the bus,
whatever backend produces it.

It subscribes to the planner's goals and commands, its show state (``show/state``: step
changes, timeouts, the end of the show) and to the robots' poses:

- ``truth=True`` (simulation): the simulator's true poses on ``sim/truth`` (SSPO layout, the
  frame field counting control ticks). Tick k is measured once the truth, goals and commands
  of tick k are all in, or, when some never come (the planner was down), once the truth of
  tick k + ``lag`` has arrived and ``patience`` wall seconds have passed since tick k's first
  message (zenoh keeps the order of one key, not across keys), so every simulated tick has
  its row, in tick order;
- ``truth=False`` (the lab): the tracker's poses. Each goals message is one tick, measured on
  the newest poses received before it and that tick's commands (published just before it).

The node is passive: it never publishes, so it can listen to any run, in any process.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from planner.robot import RobotType
from swarmstage.ids import rows_of
from swarmstage.measure import (
    Meter,
    Referee,
    RunResult,
    TraceRecorder,
    animation_figures,
    build_result,
)
from swarmstage.messages import NO_STEP, CommandsMsg, GoalsMsg, PosesMsg, ShowReply
from swarmstage.node import Node

log = logging.getLogger(__name__)


@dataclass
class _Tick:
    poses: PosesMsg | None = None
    goals: GoalsMsg | None = None
    cmd: CommandsMsg | None = None
    since: float = field(default_factory=time.monotonic)  # its first message, monotonic s


class MeasureNode:
    """Args: node: the bus node. robot: the fleet's robot type. ids: (n,) fleet ids (the
    robot order of every array). steps: the show's step names (until a state message names
    them). truth: measure on the simulator's truth instead of the tracker's poses. lag: ticks
    of truth, and patience: wall s, after which a tick with missing goals or commands is
    measured anyway."""

    def __init__(
        self,
        node: Node,
        robot: RobotType,
        ids: np.ndarray,
        *,
        steps: tuple[str, ...] = (),
        truth: bool = False,
        lag: int = 3,
        patience: float = 0.5,
    ) -> None:
        self.node = node
        self.robot = robot
        self.ids = np.asarray(ids, np.int64)
        n = self.ids.shape[0]
        radius = np.full(n, robot.radius)
        self.meter = Meter(robot, radius, self.ids)
        self.trace = TraceRecorder(self.ids, radius)
        self.truth = truth
        self.lag = lag
        self.patience = patience
        self.names = dict(enumerate(steps))
        self.step = NO_STEP  # the step of the newest measured tick with one (trace "step")
        self.finished = False  # the planner announced the end of the show
        self.done_below = 0  # truth mode: every tick below this has been measured
        self.measured = 0  # ticks measured
        self._pending: dict[int, _Tick] = {}
        self._newest_truth = -1
        self._latest: PosesMsg | None = None  # poses mode: the newest tracked poses
        self._cmds: dict[int, CommandsMsg] = {}  # poses mode: commands waiting for their goals
        self._timeouts: list[int] = []  # steps the show runner timed out, not yet marked
        # animation clocks [start s, end s or inf] from the planner's show state (section 12)
        self._clocks: list[list[float]] = []
        k = node.keys
        if truth:
            node.subscribe(k.truth, PosesMsg, self.on_truth)
        else:
            node.subscribe(k.poses, PosesMsg, self.on_poses, latest_only=True)
        node.subscribe(k.goals, GoalsMsg, self.on_goals)
        node.subscribe(k.cmd, CommandsMsg, self.on_commands)
        node.subscribe(k.show_state, ShowReply, self.on_state)

    # ----------------------------------------------------------------------------- inputs
    def on_truth(self, msg: PosesMsg) -> None:
        tick = int(msg.frame)
        if tick >= self.done_below:
            self._slot(tick).poses = msg
            self._newest_truth = max(self._newest_truth, tick)
            self.measure_due()

    def on_poses(self, msg: PosesMsg) -> None:
        self._latest = msg

    def on_goals(self, msg: GoalsMsg) -> None:
        if self.truth:
            if msg.tick >= self.done_below:
                self._slot(msg.tick).goals = msg
                self.measure_due()
            return
        cmd = self._cmds.pop(msg.tick, None)
        for old in [k for k in self._cmds if k < msg.tick]:
            del self._cmds[old]
        self._measure(msg.stamp, self._latest, msg, cmd)

    def on_commands(self, msg: CommandsMsg) -> None:
        if self.truth:
            if msg.tick >= self.done_below:
                slot = self._slot(msg.tick)
                if slot.cmd is None:  # the tick's own, not a later operator stop's zeros
                    slot.cmd = msg
                    self.measure_due()
        elif msg.tick not in self._cmds:
            self._cmds[msg.tick] = msg

    def on_state(self, msg: ShowReply) -> None:
        """The planner's show state after each change; ``message`` says why."""
        if msg.message == "load":
            self.names = {}
        if msg.step != NO_STEP and msg.step_name:
            self.names[msg.step] = msg.step_name
        if msg.message == "timeout":
            # the step before the new one (or the last one, when the show ended) timed out
            step = msg.steps - 1 if msg.step == NO_STEP else msg.step - 1
            # marked when its transition ends, or now if it has ended already (keys may
            # arrive out of order: the next step's goals before this)
            if step == self.meter.step or not self.meter.stuck_after(step):
                self._timeouts.append(step)
        if msg.state == "finished":
            self.finished = True
        self._on_animation(msg.message)

    def _on_animation(self, message: str) -> None:
        """``animate <start>`` / ``animated <start> <end>`` (the planner node's notes)."""
        words = message.split()
        try:
            if words and words[0] == "animate" and len(words) == 2:
                start = float(words[1])
                if not any(c[0] == start for c in self._clocks):
                    self._clocks.append([start, float("inf")])
            elif words and words[0] == "animated" and len(words) == 3:
                start, end = float(words[1]), float(words[2])
                for c in self._clocks:
                    if c[0] == start:
                        c[1] = end
                        break
                else:
                    self._clocks.append([start, end])
        except ValueError:
            log.warning("unreadable animation note in the show state: %r", message)

    def anim_time(self, t: float) -> float:
        """The animation time (s) of a tick at time t, NaN outside an animation."""
        for start, end in self._clocks:
            if start < t <= end + 1e-9:
                return t - start
        return float("nan")

    def run(self, stop: threading.Event, poll: float = 0.05) -> None:
        """The node's loop: handle messages, and measure overdue ticks even when none come."""
        while not stop.is_set():
            self.node.spin_once(poll)
            self.measure_due()

    # ----------------------------------------------------------------------------- ticks
    def _slot(self, tick: int) -> _Tick:
        slot = self._pending.get(tick)
        if slot is None:
            slot = self._pending[tick] = _Tick()
        return slot

    def measure_due(self, *, flush: bool = False) -> None:
        """Measure the pending ticks in order while the oldest is complete or overdue."""
        while self._pending:
            tick = min(self._pending)
            slot = self._pending[tick]
            complete = slot.poses is not None and slot.goals is not None and slot.cmd is not None
            overdue = (
                self._newest_truth >= tick + self.lag
                and time.monotonic() - slot.since >= self.patience
            )
            if not (complete or overdue or flush):
                return
            del self._pending[tick]
            self.done_below = tick + 1
            if slot.poses is None:
                continue  # goals or commands of a tick the simulator never announced
            self._measure(slot.poses.stamp, slot.poses, slot.goals, slot.cmd)

    def _measure(
        self, t: float, poses: PosesMsg | None, goals: GoalsMsg | None, cmd: CommandsMsg | None
    ) -> None:
        n = self.ids.shape[0]
        pose = np.full((n, 3), np.nan)
        alive = np.zeros(n, bool)
        if poses is not None:
            rows = rows_of(self.ids, poses.ids)
            known = rows >= 0
            alive[rows[known]] = poses.valid[known]
            # the truth has every robot, a failed one too (an obstacle where it stopped); of
            # the tracker's poses only the valid ones say where a robot is now
            use = known & (poses.locked if self.truth else poses.valid & poses.locked)
            pose[rows[use]] = poses.poses[use]
        goal = assigned_goals(self.ids, goals)
        v, w = np.zeros(n), np.zeros(n)
        if cmd is not None:
            rows = rows_of(self.ids, cmd.ids)
            ok = rows >= 0
            v[rows[ok]], w[rows[ok]] = cmd.v[ok], cmd.w[ok]
        step = NO_STEP
        if goals is not None and goals.step != NO_STEP:
            step = goals.step
            if step != self.meter.step:
                self._mark_timeouts()
            self.step = step
        # who belongs in the pattern: in simulation the robots alive in the truth (a robot
        # the simulator failed is out of it); on the lab PC every fleet robot (a lost one too)
        belong = alive if self.truth else np.ones(n, bool)
        self.meter.tick(t, pose[:, :2], goal, step, self.names.get(step, ""), v, w, alive=belong)
        self.trace.add(t, pose, goal, v, w, self.step, alive, anim=self.anim_time(t))
        self.measured += 1

    def _mark_timeouts(self) -> None:
        """The step being measured ends: stuck if the show runner timed it out."""
        if self.meter.step in self._timeouts:
            self._timeouts.remove(self.meter.step)
            self.meter.stuck()

    # ----------------------------------------------------------------------------- result
    def finish(self) -> None:
        """Measure every tick still pending and close the last transition (call once the
        node has stopped: no more messages)."""
        self.measure_due(flush=True)
        self._mark_timeouts()
        self.meter.close()

    def result(
        self,
        *,
        wall_time: float,
        extra: dict,
        sim_time: float | None = None,
        referee: Referee | None = None,
        events: list[tuple[str, float, list[int]]] = (),
    ) -> RunResult:
        """The run's result (after :meth:`finish`). ``events``: (kind, time, robot ids) of
        the perturbations and failures the backend applied; ``sim_time``: s the run's clock
        ran (default: the measured ticks' span)."""
        for kind, t, robots in events:
            self.meter.event(kind, t, robots)
        m = self.meter
        if sim_time is None:
            span = 0.0 if m.first_time is None else m.last_time - m.first_time
            sim_time = span + self.robot.control_period if m.ticks else 0.0
        animated = animation_figures(self.trace.arrays(), self.names, self.robot.min_goal_spacing)
        if animated:
            extra = {**extra, "animated": animated}
        return build_result(
            m,
            self.trace,
            sim_time=sim_time,
            wall_time=wall_time,
            finished=self.finished,
            extra=extra,
            referee=referee,
        )


def assigned_goals(ids: np.ndarray, goals: GoalsMsg | None) -> np.ndarray:
    """(n, 2) each fleet robot's assigned goal (fleet order ``ids``), NaN where none."""
    out = np.full((ids.shape[0], 2), np.nan)
    if goals is None or goals.step == NO_STEP or goals.positions.shape[0] == 0:
        return out
    rows = rows_of(ids, goals.ids)
    has = (goals.assignment >= 0) & (rows >= 0)
    out[rows[has]] = goals.positions[goals.assignment[has]]
    return out

"""Show progression: which step the swarm is drawing, when it has converged, when to move on.

A step starts *moving*; once every controlled robot is within CONVERGED_DISTANCE of its goal it
is *holding*; a robot drifting beyond UNCONVERGED_DISTANCE (a perturbation) sends it back to
moving and restarts the hold; after ``hold`` seconds of holding the next step starts; after the
last one the show is *finished*. ``stop`` halts every robot until ``next``/``goto``/``load``.

A step's timeout lives here, and only here: a step that has not moved on after
``timeout_factor * bound + timeout_pad`` seconds, where ``bound`` is max_i(distance_i) / vmax
at the step's first tick with goals (docs/architecture.md section 10), is recorded in
``timed_out`` and the show moves on with reason "timeout". A step also waits for robots it was
drawn with that are lost and still searched for (``awaited``, planner.failures.LostRobots
.awaited: at most SEARCH_FOR s each): meanwhile it does not converge, and its timeout clock
stands still (``waited``, s), so a robot the tracker lost at rest is found and rejoins before
the step moves on (campaign default seed 0 episodes 3, 9, 34 timed out while the search was
under way). So does it while robots clear the way for a moving obstacle (``clearing``,
planner.clearing): a person walking along a bar at 0.04 m/s holds its robots aside for half a
minute (campaign episode 140 timed out). Pure logic on the planner's
Commands: the same runner serves the ideal loop, the planner node on the bus and the lab PC.

A dynamic step (docs/architecture.md section 12) first forms its a = 0 formation like a static
step; at its first convergence the animation clock starts (``anim_start``) and runs a = 0 ..
duration with the goals moving every tick (:meth:`ShowRunner.goal_motion`, which the planner
calls on its goals each tick); convergence is not asked for meanwhile. When a reaches the
duration (``anim_end``) the final formation is held like a static step's: ``hold`` s once
every robot is within CONVERGED_DISTANCE. The timeout grows by the duration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.goals import Goals
from planner.motion import StepMotion
from planner.show import Show

CONVERGED_DISTANCE = 0.01  # m: a robot this close has arrived (docs/architecture.md section 10)
UNCONVERGED_DISTANCE = 0.02  # m: hysteresis before a converged step counts as moving again

STATES = ("idle", "moving", "holding", "stopped", "finished")


@dataclass(frozen=True)
class StepChange:
    """What the caller must do after an update: load these patterns (None: stop the robots)."""

    step: int  # new step index, -1 when none
    reason: str  # one of REASONS


REASONS = ("start", "converged", "goto", "next", "load", "stop", "finished", "timeout")


class ShowRunner:
    """Drives a Show step by step from the planner's per-tick distances to goals.

    max_speed: m/s, the robots' top speed (the bound's vmax); None: steps never time out.
    timeout_factor, timeout_pad: a step times out after factor * bound + pad seconds.
    """

    def __init__(
        self,
        show: Show | None = None,
        *,
        max_speed: float | None = None,
        timeout_factor: float = 4.0,
        timeout_pad: float = 30.0,
    ) -> None:
        if max_speed is not None and not max_speed > 0:
            raise ValueError(f"max_speed must be > 0 m/s, got {max_speed}")
        self.show = show
        self.max_speed = max_speed
        self.timeout_factor = float(timeout_factor)
        self.timeout_pad = float(timeout_pad)
        self.step = -1
        self.state = "idle"
        self.converged_since: float | None = None
        self.first_converged: float | None = None  # when the current step first converged
        self.step_started: float | None = None
        self.waited = 0.0  # s of the current step spent waiting (lost robots, clearing the way)
        self._last_update: tuple[float, bool] | None = None  # (s, paused) at the last update
        self.bound: float | None = None  # s, the current step's bound (None: no goals yet)
        self.timed_out: list[int] = []  # the steps that timed out, in order
        self.motion: StepMotion | None = None  # the current step's goal motion (dynamic steps)
        self.anim_start: float | None = None  # s: when the animation clock started
        self.anim_end: float | None = None  # s: when it reached the step's duration

    @property
    def timeout(self) -> float | None:
        """s after its start at which the current step times out (None: not known yet)."""
        if self.bound is None or self.max_speed is None:
            return None
        extra = self.motion.step.duration if self.motion is not None else 0.0
        return self.timeout_factor * self.bound + self.timeout_pad + extra + self.waited

    # ----------------------------------------------------------------------------- animation
    @property
    def animating(self) -> bool:
        """The animation clock of the current step runs."""
        return (
            self.motion is not None
            and self.anim_start is not None
            and self.anim_end is None
            and self.state in ("moving", "holding")
        )

    def anim_time(self, t: float) -> float:
        """The animation time a (s) at time t while the clock runs, NaN otherwise (the trace's
        ``anim``)."""
        if not self.animating:
            return math.nan
        assert self.motion is not None and self.anim_start is not None
        return min(max(t - self.anim_start, 0.0), self.motion.step.duration)

    def motion_time(self, t: float) -> float:
        """The animation time the goals are shown at: 0 while forming, then a, then the
        duration (the final formation)."""
        if self.motion is None or self.anim_start is None:
            return 0.0
        if self.anim_end is not None:
            return self.motion.step.duration
        return min(max(t - self.anim_start, 0.0), self.motion.step.duration)

    def goal_motion(self, goals: Goals, t: float) -> tuple[np.ndarray, np.ndarray] | None:
        """(positions (m, 2) m, velocities (m, 2) m/s) of the planner's rest goals at time t,
        or None when the step does not animate (the planner keeps its goals)."""
        if self.motion is None or self.state not in ("moving", "holding"):
            return None
        positions, velocities = self.motion.at(goals, self.motion_time(t))
        if not self.animating:
            velocities[:] = 0.0  # forming or holding: the goals stand still
        return positions, velocities

    @property
    def step_name(self) -> str:
        if self.show is None or not 0 <= self.step < len(self.show.steps):
            return ""
        return self.show.steps[self.step].name

    def patterns(self):
        """The current step's patterns (empty when stopped, idle or finished)."""
        if self.state in ("moving", "holding") and self.show is not None:
            return self.show.steps[self.step].patterns
        return ()

    # ----------------------------------------------------------------------------- commands
    def load(self, show: Show, t: float) -> StepChange:
        self.show = show
        return self._goto(0, t, "load")

    def start(self, t: float) -> StepChange:
        if self.show is None:
            raise ValueError("no show loaded")
        return self._goto(0, t, "start")

    def next(self, t: float) -> StepChange:
        return self._goto(self.step + 1, t, "next")

    def goto(self, step: int, t: float) -> StepChange:
        if self.show is None or not 0 <= step < len(self.show.steps):
            count = 0 if self.show is None else len(self.show.steps)
            raise ValueError(f"no step {step} (the show has {count} steps)")
        return self._goto(step, t, "goto")

    def stop(self) -> StepChange:
        self.state = "stopped"
        self.converged_since = None
        return StepChange(self.step, "stop")

    def _goto(self, step: int, t: float, reason: str) -> StepChange:
        assert self.show is not None
        self.converged_since = None
        self.first_converged = None
        self.bound = None
        if step >= len(self.show.steps):
            self.motion = None
            self.state = "finished"
            # a last step that timed out ends the show with that reason
            return StepChange(-1, "timeout" if reason == "timeout" else "finished")
        self.step = step
        self.state = "moving"
        self.step_started = t
        self.waited = 0.0
        self._last_update = None
        self.anim_start = self.anim_end = None
        current = self.show.steps[step]
        self.motion = StepMotion(current) if current.dynamic else None
        return StepChange(step, reason)

    # ----------------------------------------------------------------------------- progress
    def update(
        self,
        t: float,
        distance: np.ndarray,
        has_goal: np.ndarray,
        awaited: np.ndarray | None = None,
        clearing: np.ndarray | None = None,
    ) -> StepChange | None:
        """Feed one tick: ``distance`` (n,) m from each robot to its goal, ``has_goal`` (n,)
        bool, ``awaited`` (n,) bool robots without a goal the step waits for (lost, searched
        for), ``clearing`` (n,) bool robots clearing the way for a moving obstacle
        (planner.clearing: the step waits for it to pass, its timeout clock stands still).
        Returns a StepChange when the step advanced (or the show finished), by convergence
        and hold or by the step's timeout."""
        if self.state not in ("moving", "holding") or self.show is None:
            self._last_update = None
            return None
        waiting = awaited is not None and bool(np.any(awaited))
        paused = waiting or (clearing is not None and bool(np.any(clearing)))
        # the time since the previous update counts as waited if the step waited then
        if self._last_update is not None and self._last_update[1]:
            self.waited += max(0.0, t - self._last_update[0])
        self._last_update = (t, paused)
        d = np.asarray(distance)[np.asarray(has_goal, bool)]
        if d.size == 0:
            return None
        if self.bound is None and self.max_speed is not None:
            self.bound = float(d.max() / self.max_speed)
        if self.motion is not None and self.anim_end is None:
            change = self._update_animation(t, d)
            if change is not None or self.anim_end is None:
                return change
        if self.converged_since is None:
            if not waiting and np.all(d < CONVERGED_DISTANCE):
                self.converged_since = t
                self.state = "holding"
                if self.first_converged is None:
                    self.first_converged = t
        elif waiting or np.any(d > UNCONVERGED_DISTANCE):
            self.converged_since = None
            self.state = "moving"
        hold = self.show.steps[self.step].hold
        if self.converged_since is not None and t - self.converged_since >= hold - 1e-9:
            return self._goto(self.step + 1, t, "converged")
        return self._check_timeout(t)

    def _check_timeout(self, t: float) -> StepChange | None:
        """The step's timeout (s since it started): on to the next step, marked as timed out."""
        timeout = self.timeout
        if (
            timeout is not None
            and self.step_started is not None
            and t - self.step_started > timeout  # (timeout includes the time waited)
        ):
            self.timed_out.append(self.step)
            return self._goto(self.step + 1, t, "timeout")
        return None

    def _update_animation(self, t: float, d: np.ndarray) -> StepChange | None:
        """A dynamic step before its final hold: form, then run the animation clock."""
        assert self.motion is not None
        if self.anim_start is None:
            if np.all(d < CONVERGED_DISTANCE):
                self.anim_start = t  # the a = 0 formation stands: the clock starts
                if self.first_converged is None:
                    self.first_converged = t
        elif t - self.anim_start >= self.motion.step.duration - 1e-9:
            self.anim_end = t  # the final formation: held from here like a static step
            self.state = "moving"
            self.converged_since = None
            return None
        return self._check_timeout(t)

"""The planner node: poses in, commands / goals / patterns / show state out, the show queryable.

In lockstep (simulation) it answers each ClockMsg tick once the poses of that tick's last frame
have arrived (TickGate); on the lab PC it ticks on the wall clock at the control rate
(:meth:`PlannerNode.run_wall_clock`), where a tick whose newest poses are older than
``pose_timeout`` commands every robot to stand still until poses come again (a dead camera or
tracker never leaves robots driving on stale poses).

Stale poses and unidentified robots (docs/architecture.md section 13): a robot whose pose is not
fresh -- not detected for more than ``stale_after`` (0.25 s: the tracker's age of its row plus
the age of the poses message at the tick), or its ID not verified (locked) -- keeps its goal but
is commanded v = w = 0 on the next tick, and the others avoid it as a static obstacle at its
last pose; it moves again on the first tick its track is fresh and locked. A robot not detected
(locked and valid) for more than ``lost_goal_after`` (1 s of stamp time, planner.failures.
LostRobots) is inactive: no goal (the goals are regenerated for the others), still a static
obstacle at its last pose; detected again, it is active and the goals are regenerated with it.
Robot-shaped detections without an ID (``obstacles/anonymous``, swarmstage.nodes.tracker_node)
are disks every robot avoids alone (Planner.step(moving=...)): the newest message's, whatever
its age (a robot without an ID is commanded nothing: it stays where it was seen), and every
disk of an earlier message that is gone from the newer ones without being explained: it is
remembered where it was last seen until a robot is detected (locked, valid, age 0) within
``EXPLAINED_WITHIN`` of it (no other robot fits there: that robot was it, or it is gone) or a
new anonymous disk within a robot radius replaces it. A disk inside a fresh robot's body is
moved out of it to touching distance, or left out if it fits nowhere beside the fresh robots
(:meth:`PlannerNode._out_of_bodies`). The external obstacles (``obstacles``:
motion capture, intruders) move: their newest message is used while it is at most
``obstacle_max_age`` (0.5 s) older than the tick.

After every change of the show (start, converged, timeout, next, goto, load, stop, finished)
it publishes its state (the ShowReply a "status" request would get, ``message`` = the reason)
on ``show/state``: the measurement listener learns there which steps timed out.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from planner.failures import LOST_GOAL_AFTER, STALE_AFTER, FailureDetector, LostRobots
from planner.planner import Commands, Planner
from planner.robot import RobotType
from planner.show import Show
from planner.showrun import ShowRunner
from swarmstage.ids import rows_of
from swarmstage.lockstep import TickGate
from swarmstage.messages import (
    NO_STEP,
    ClockMsg,
    CommandsMsg,
    GoalsMsg,
    ObstaclesMsg,
    PatternOutline,
    PatternsMsg,
    PosesMsg,
    ShowReply,
    ShowRequest,
)
from swarmstage.node import Node

log = logging.getLogger(__name__)

EXPLAINED_WITHIN = 2.0 / 3.0  # of the robot's diameter (0.06 m for the e-puck, as the
# tracker's unidentified memory): a robot detected this close to a remembered anonymous disk
# stands where that disk was, so the disk was that robot, or it is gone
REMEMBERED_CLEAR_AFTER = 2.0  # s: a disk remembered this long keeps goals clear of it (below:
# a robot gone for a frame or two, soon detected again; goals are not pushed about for it)
STANDING_WITHIN = 0.015  # m: an anonymous disk this close to one of the last message is
# the same one standing (the tracker's pose noise of a robot at rest is about a millimetre)


class PlannerNode:
    """Args:
    node: the bus node (its session, keys, inbox).
    robot: the robot type of the fleet.
    ids: (n,) fleet robot ids, the planner's robot order.
    show: the show to run (None: wait for a "load" request).
    lockstep: answer ClockMsg ticks (simulation) instead of ticking on the wall clock.
    start_when_locked: start the show once every robot's ID has been locked (or after
        ``start_timeout`` s of poses, with the robots seen so far).
    load_show: turns a "load" request's text (a show name or TOML text) into a Show.
    state_path: file where the show step survives a planner restart.
    pose_timeout: s (wall clock only): older poses stop every robot; None: never.
    step_timeout: (factor, pad) of the show runner's step timeout (planner.showrun).
    stale_after: s, the longest a robot's pose may go without a detection before the robot
        is stopped (module docstring).
    lost_goal_after: s, the longest a robot may go without a detection before it loses its
        goal (module docstring).
    obstacle_max_age: s, an obstacles message older than this at a tick is not used.
    arena_half: (2,) m, the arena's half extent (the paths around obstacles stay inside).
    detect_failures: declare robots that are commanded but do not move failed (planner.failures).
    """

    def __init__(
        self,
        node: Node,
        robot: RobotType,
        ids: np.ndarray,
        *,
        seed: int = 0,
        show: Show | None = None,
        lockstep: bool = True,
        start_timeout: float = 10.0,
        load_show: Callable[[str], Show] | None = None,
        state_path: str | Path | None = None,
        pose_timeout: float | None = None,
        step_timeout: tuple[float, float] = (4.0, 30.0),
        stale_after: float = STALE_AFTER,
        lost_goal_after: float = LOST_GOAL_AFTER,
        obstacle_max_age: float = 0.5,
        arena_half: np.ndarray | None = None,
        detect_failures: bool = False,
    ) -> None:
        if not stale_after >= 0 or not obstacle_max_age >= 0:
            raise ValueError("stale_after and obstacle_max_age must be >= 0 s")
        self.node = node
        self.robot = robot
        self.ids = np.asarray(ids, np.int64)
        # the show's static obstacles (the arena's included) and, with detect_failures, the
        # failure rule of docs/architecture.md section 13 (commanded, not moving)
        self.planner = Planner(
            robot,
            seed=seed,
            ids=self.ids,
            obstacles=() if show is None else show.obstacle_polygons,
            arena_half=arena_half,
            failures=FailureDetector() if detect_failures else None,
        )
        self.runner = ShowRunner(
            show,
            max_speed=robot.max_speed,
            timeout_factor=step_timeout[0],
            timeout_pad=step_timeout[1],
        )
        self.pose_timeout = pose_timeout
        self.stale_ticks = 0  # wall-clock ticks whose poses were older than pose_timeout
        self.lockstep = lockstep
        self.start_timeout = start_timeout
        self.load_show = load_show
        # where the show state survives a planner restart: {"show": name, "step": k}
        self.state_path = None if state_path is None else Path(state_path)
        self.resume_step = self._read_state(show)
        self.prime(show)
        self.gate = TickGate()
        n = self.ids.shape[0]
        self.poses = np.full((n, 3), np.nan)  # last known pose per robot, fleet order
        self.valid = np.zeros(n, bool)  # seen now or coasting
        self.loss = LostRobots(n, lost_goal_after)  # last detections: who keeps a goal
        self.ever_locked = np.zeros(n, bool)
        # (n, 2) m, where each robot was last detected (age 0): the tracker coasts a lost
        # track on at its old velocity, but the robot was stopped, so the truth lies between
        self.detected_at = np.full((n, 2), np.nan)
        self.coast_path_ticks = 0  # ticks with a stale robot's coast path among the obstacles
        self.stale_after = float(stale_after)
        self.age = np.full(n, np.inf)  # s since the last detection, at the poses' stamp
        self.locked = np.zeros(n, bool)  # ID verified in the latest poses
        self.held = 0  # robot-ticks stood still on a stale pose, their goal kept
        self.late_ticks = 0  # ticks whose newest poses were older than stale_after
        self._late_warned = -1e9
        self.coast_holds = 0  # robot-ticks held because a track coasted beside an anonymous disk
        self.obstacle_max_age = float(obstacle_max_age)
        self.obstacles: ObstaclesMsg | None = None  # the tracker's newest (obstacles/anonymous)
        self.external: ObstaclesMsg | None = None  # the newest on the obstacles key (motion
        # capture, the simulator's intruders): each source's own newest message is used
        # (k, 2) m: anonymous disks no longer in the tracker's newest message, not explained
        self.remembered = np.zeros((0, 2))
        self.remembered_since = np.zeros(0)  # (k,) s: the stamp each disk was last published
        self.remembered_max = 0  # the most disks remembered at once
        # (k, 2) m, (k,) s: the tracker's anonymous disks of its newest message, each with the
        # stamp since which a disk has been published there (within STANDING_WITHIN)
        self.standing = np.zeros((0, 2))
        self.standing_since = np.zeros(0)
        self.remembered_ticks = 0  # ticks that avoided at least one remembered disk
        self.obstacle_ticks = 0  # ticks that avoided at least one obstacle disk
        self.obstacles_dropped = 0  # ticks whose newest obstacles were too old to use
        self.obstacles_behind = 0  # poses that came before the obstacles of their frame
        self.disks_moved_out = 0  # disk-ticks: a tracker disk inside a fresh robot moved out
        self.disks_left_out = 0  # disk-ticks: one that fits nowhere beside the fresh robots
        self.last_stamp = 0.0
        self.first_stamp: float | None = None
        self.tick = 0
        self.last_commands: Commands | None = None
        self.tick_ms = 0.0
        self.ticks = 0
        self.unknown_ids = 0  # pose rows for ids outside the fleet
        # --- issue 19 (swarmstage.security.guards): poses far from physics are refused
        from swarmstage.security.guards import PoseGuard

        self.pose_guard = PoseGuard(robot.max_speed, f"{node.name}: poses")
        # ---
        k = node.keys
        # obstacles before poses: the tracker publishes a frame's obstacles first
        node.subscribe(k.anonymous, ObstaclesMsg, self.on_obstacles, latest_only=not lockstep)
        node.subscribe(k.obstacles, ObstaclesMsg, self.on_external, latest_only=not lockstep)
        node.subscribe(k.poses, PosesMsg, self.on_poses, latest_only=not lockstep)
        if lockstep:
            node.subscribe(k.clock, ClockMsg, self.on_clock)
        node.serve(k.show, ShowRequest, self.on_show_request)
        for key in (k.cmd, k.goals, k.patterns, k.show_state):
            node.advertise(key)

    def prime(self, show: Show | None) -> float:
        """Every step's goals for the whole fleet into the goal cache, and the robot type's
        table of trackable polygons (NH-ORCA's first call): a step change on the tick is then a
        cache hit, not a Lloyd run of hundreds of ms. Returns the seconds it took."""
        from planner.goals import generate_goals
        from planner.motion import StepMotion
        from planner.tracking import trackable_polygon

        t0 = time.perf_counter()
        trackable_polygon(np.zeros(1), np.zeros(1), self.robot)
        for step in () if show is None else show.steps:
            goals = generate_goals(
                step.patterns,
                self.ids.shape[0],
                seed=self.planner.seed,
                min_spacing=self.robot.min_goal_spacing,
            )
            if step.dynamic:  # a frame sequence's frame goals, ahead of its animation
                StepMotion(step).prepare(goals)
        return time.perf_counter() - t0

    # ----------------------------------------------------------------------------- inputs
    def on_poses(self, msg: PosesMsg) -> None:
        msg = self.pose_guard.check(msg)  # issue 19: None = far from physics, refused
        if msg is None:
            return
        rows = rows_of(self.ids, msg.ids)
        known = rows >= 0
        self.unknown_ids += int(np.count_nonzero(~known))
        locked = known & msg.locked
        r = rows[locked]
        self.poses[r] = msg.poses[locked]
        self.valid[:] = False
        self.valid[r] = msg.valid[locked]
        self.ever_locked[r] = True
        seen = msg.valid[locked]  # on a live track: detected msg.age s before the stamp
        now = seen & (msg.age[locked] == 0.0)  # detected in this very frame
        self.detected_at[r[now]] = msg.poses[locked][now, :2]
        self._explain(msg.poses[locked][now, :2])
        self.loss.detected(r[seen], msg.stamp - msg.age[locked][seen])
        # freshness: rows in doubt (not locked) keep their last verified pose, stopped
        self.age[:] = np.inf
        self.age[r] = msg.age[locked]
        self.locked[:] = False
        self.locked[r] = True
        self.last_stamp = float(msg.stamp)
        if self.obstacles is not None and self.obstacles.stamp < self.last_stamp:
            self.obstacles_behind += 1
        if self.first_stamp is None:
            self.first_stamp = self.last_stamp
        if self.lockstep:
            self.gate.on_frame(msg.frame)
            self._answer_due()

    def on_obstacles(self, msg: ObstaclesMsg) -> None:
        if self.obstacles is None or msg.stamp >= self.obstacles.stamp:
            old = self.obstacles
            if old is not None and len(old):
                self.remembered = np.vstack([self.remembered, old.positions])
                self.remembered_since = np.concatenate(
                    [self.remembered_since, np.full(len(old), float(old.stamp))]
                )
                # this frame's poses may have come first (zenoh orders keys on their own):
                # a robot detected in them explains its disk of the frame before
                self._explain(self.poses[self.locked & self.valid & (self.age == 0.0), :2])
            # a new detection within a robot radius replaces a remembered disk
            self._forget(msg.positions, self.robot.radius)
            self._stand(msg)
            self.remembered_max = max(self.remembered_max, self.remembered.shape[0])
            self.obstacles = msg

    def _explain(self, detected: np.ndarray) -> None:
        """Forget the remembered anonymous disks within EXPLAINED_WITHIN of a robot detected
        now at ``detected`` (k, 2) m."""
        if self.remembered.shape[0] and detected.shape[0]:
            within = EXPLAINED_WITHIN * 2.0 * self.robot.radius
            self._forget(detected, within)

    def _forget(self, others: np.ndarray, within: float) -> None:
        """Forget the remembered disks within ``within`` m of any of ``others`` (j, 2) m."""
        keep = _far_from(self.remembered, others, within)
        self.remembered = self.remembered[keep]
        self.remembered_since = self.remembered_since[keep]

    def _stand(self, msg: ObstaclesMsg) -> None:
        """Carry each disk's standing-since stamp over from the last message where a disk of
        it lies within STANDING_WITHIN; a disk new there stands since ``msg.stamp``."""
        since = np.full(len(msg), float(msg.stamp))
        if len(msg) and self.standing.shape[0]:
            d = np.linalg.norm(msg.positions[:, None, :] - self.standing[None, :, :], axis=2)
            j = np.argmin(d, axis=1)
            there = d[np.arange(len(msg)), j] <= STANDING_WITHIN
            since[there] = self.standing_since[j[there]]
        self.standing = np.array(msg.positions, np.float64).reshape(-1, 2)
        self.standing_since = since

    def remembered_clear(self, stamp: float) -> np.ndarray:
        """(k, 2) m: the disks remembered for REMEMBERED_CLEAR_AFTER s or more at ``stamp``
        (s): goals keep min_goal_spacing from them. Campaign default seed 0 episode 50: an
        anonymous disk the tracker published once beside a reflection, never explained, sat
        47 mm from a goal: its robot spun 25 s short of it, the step stuck."""
        old = stamp - self.remembered_since >= REMEMBERED_CLEAR_AFTER
        return self.remembered[old]

    def standing_clear(self, stamp: float) -> np.ndarray:
        """(k, 2) m: the tracker's anonymous disks published at one place (STANDING_WITHIN)
        for REMEMBERED_CLEAR_AFTER s or more at ``stamp`` (s): goals keep min_goal_spacing
        from them too. Campaign default seed 0 episode 175: two reflections 36 mm apart, an
        anonymous robot from the first frame to the last (tracker.tracker: such a pair stays
        an obstacle), sat 43 mm from a goal: its robot stood 64 mm short of it for 20 s."""
        old = stamp - self.standing_since >= REMEMBERED_CLEAR_AFTER
        return self.standing[old]

    def on_external(self, msg: ObstaclesMsg) -> None:
        if self.external is None or msg.stamp >= self.external.stamp:
            self.external = msg

    def fresh(self, stamp: float) -> np.ndarray:
        """(n,) bool: robots whose pose at ``stamp`` (s) is fresh: ID verified, on a live
        track, detected at most ``stale_after`` s before (the row's age plus the poses'
        age at the tick)."""
        lag = max(0.0, stamp - self.last_stamp)
        fresh = self.locked & self.valid & (self.age + lag <= self.stale_after)
        # a robot-shaped detection without an ID while a track coasts may be that robot, just
        # picked up and put down there: the coasting robots (not detected in the latest frame)
        # stand still until the tracker sorts it out, rather than drive on a pose it left
        msg = self.obstacles
        if msg is not None and len(msg) and stamp - msg.stamp <= self.obstacle_max_age:
            seen = fresh & (self.age == 0.0)
            away = np.ones(len(msg), bool)
            if seen.any():
                own = self.poses[seen, :2]
                d = np.linalg.norm(msg.positions[:, None, :] - own[None, :, :], axis=2)
                away = d.min(axis=1) >= self.robot.radius
            if away.any():
                self.coast_holds += int(np.count_nonzero(fresh & ~seen))
                fresh &= seen
        return fresh

    def coast_paths(self, fresh: np.ndarray, among: np.ndarray | None = None):
        """Static disks (positions (k, 2) m, velocities (k, 2) zeros, radii (k,) m) along each
        stale robot's coast path, from where it was last detected to its coasted pose, or None;
        ``among`` (n,) bool: only these robots' paths (default every stale robot's).

        A track that lost its detections is coasted by the tracker at its last velocity, but a
        robot that is not fresh is commanded to stop, so it stands somewhere on that segment
        (it cannot have gone further at the speed it had). The planner avoids the robot at its
        coasted pose; these disks, at most half a radius apart, cover the rest of the segment
        (a campaign episode had a robot stopped 45 mm short of its coasted pose, and another
        drove into it)."""
        stale = ~fresh & self.ever_locked & np.isfinite(self.detected_at[:, 0])
        stale &= np.isfinite(self.poses[:, 0])
        if among is not None:
            stale &= among
        if not stale.any():
            return None
        start, end = self.detected_at[stale], self.poses[stale, :2]
        length = np.linalg.norm(end - start, axis=1)
        spacing = 0.5 * self.robot.radius
        if length.max() < spacing:
            return None  # the disk at the coasted pose covers it
        k = int(np.ceil(length.max() / spacing))
        f = np.arange(k)[None, :, None] / k  # the coasted end itself is the robot's own disk
        points = (start[:, None, :] + f * (end - start)[:, None, :]).reshape(-1, 2)
        points = points[np.repeat(length >= spacing, k)]
        return points, np.zeros_like(points), np.full(points.shape[0], self.robot.radius)

    def moving_obstacles(self, stamp: float, fresh: np.ndarray):
        """The obstacle disks for the tick at ``stamp`` (s), or None: the tracker's anonymous
        disks (its newest message, whatever its age, and the remembered ones: module
        docstring), less any on a fresh robot's own position (its centre within a robot
        radius: that robot itself); the newest message on the obstacles key (motion capture,
        intruders), dropped when more than ``obstacle_max_age`` older than the tick; and the
        stale robots' coast paths. Each source's newest message is used on its own."""
        parts = []
        tracker = self.obstacles
        r = self.robot.radius
        if self.remembered.shape[0]:
            k = self.remembered.shape[0]
            disks = (self.remembered, np.zeros((k, 2)), np.full(k, r))
            if tracker is not None and len(tracker):
                disks = tuple(
                    np.concatenate([a, b])
                    for a, b in zip(
                        disks, (tracker.positions, tracker.velocities, tracker.radii), strict=True
                    )
                )
        elif tracker is not None and len(tracker):
            disks = (tracker.positions, tracker.velocities, tracker.radii)
        else:
            disks = None
        if disks is not None:
            keep = np.ones(disks[0].shape[0], bool)
            if fresh.any():
                own = self.poses[fresh, :2]
                d = np.linalg.norm(disks[0][:, None, :] - own[None, :, :], axis=2)
                keep = d.min(axis=1) >= r
            if keep.any():
                kept = tuple(a[keep] for a in disks)
                if fresh.any():
                    kept = self._out_of_bodies(kept, self.poses[fresh, :2])
                if kept[0].shape[0]:
                    parts.append(kept)
                if self.remembered.shape[0] and keep[: self.remembered.shape[0]].any():
                    self.remembered_ticks += 1
        msg = self.external
        if msg is not None and len(msg):
            if stamp - msg.stamp > self.obstacle_max_age:
                self.obstacles_dropped += 1
            else:
                parts.append((msg.positions, msg.velocities, msg.radii))
        if parts:
            self.obstacle_ticks += 1  # ticks with disks from the bus
        coast = self.coast_paths(fresh)
        if coast is not None:
            parts.append(coast)
            self.coast_path_ticks += 1
        if not parts:
            return None
        return tuple(np.concatenate([p[i] for p in parts]) for i in range(3))

    def _out_of_bodies(
        self, disks: tuple[np.ndarray, np.ndarray, np.ndarray], own: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The tracker's disks (centres (k, 2) m, velocities (k, 2) m/s, radii (k,) m) with none
        inside a fresh robot (positions own (j, 2) m): a body cannot stand inside another.

        A disk that overlaps a fresh robot is a displaced detection or one made of stray blobs
        (campaign episode 218 at 8.4 s: a disk 18 mm into robot 8, 5 mm from a put-down robot;
        left inside, it asked NH-ORCA to leave it at once, against the disk beside, and robot 8
        drove into the put-down one). It is moved out of the robot it overlaps most along their
        line of centres to touching distance, where it still forbids every approach, up to
        ``_OUT_PASSES`` times (out of one robot into another). One that still overlaps a fresh
        robot then fits nowhere beside them (the same episode at 9.0 s: 64 mm from one robot and
        72 mm from the other) and is left out. Counted in ``disks_moved_out`` and
        ``disks_left_out`` (disk-ticks)."""
        centres, velocities, radii = disks
        out = centres.copy()
        moved = np.zeros(out.shape[0], bool)
        reach = radii[:, None] + self.robot.radius  # (k, 1) m, centre distance at touching
        for _ in range(_OUT_PASSES):
            delta = out[:, None, :] - own[None, :, :]
            dist = np.linalg.norm(delta, axis=2)
            overlap = reach - dist
            worst = np.argmax(overlap, axis=1)
            rows = np.flatnonzero(overlap[np.arange(out.shape[0]), worst] > _OUT_TOLERANCE)
            if rows.size == 0:
                break
            j = worst[rows]
            # a disk on the robot (centres nearer than a robot radius) was that robot itself
            d = np.maximum(dist[rows, j], 1e-9)
            out[rows] = own[j] + delta[rows, j] * (reach[rows, 0] / d)[:, None]
            moved[rows] = True
        dist = np.linalg.norm(out[:, None, :] - own[None, :, :], axis=2)
        fits = np.all(dist >= reach - _OUT_TOLERANCE, axis=1)
        self.disks_moved_out += int(np.count_nonzero(moved & fits))
        self.disks_left_out += int(np.count_nonzero(~fits))
        return out[fits], velocities[fits], radii[fits]

    def on_clock(self, msg: ClockMsg) -> None:
        self.gate.on_clock(msg)
        self._answer_due()

    def _answer_due(self) -> None:
        due = self.gate.due()
        if due is not None:
            self.step(due.tick, due.time)

    # ----------------------------------------------------------------------------- tick
    def run_wall_clock(self, stop) -> int:
        """Tick at the control rate on the wall clock until ``stop`` (a threading.Event) is
        set, publishing each tick on ``clock`` (the monitor's timeline; monotonic time,
        docs/architecture.md section 2). Returns the number of ticks."""
        period = self.robot.control_period
        self.node.advertise(self.node.keys.clock)

        def on_tick(tick: int, now: float) -> None:
            self.node.drain()  # after an overrun the tick starts at once: take the newest poses
            timeout = self.pose_timeout
            if timeout is not None and self.first_stamp is not None:
                if now - self.last_stamp > timeout:
                    self.valid[:] = False  # no fresh poses: every robot stands still
                    self.stale_ticks += 1
            self.step(tick, now)
            self.node.publish(self.node.keys.clock, ClockMsg(tick, now, period))

        return self.node.spin_periodic(period, on_tick, stop)

    def step(self, tick: int, stamp: float) -> Commands:
        """One control tick on the latest poses; publishes commands (and goals, patterns)."""
        t0 = time.perf_counter()
        self.tick = tick
        if self.runner.state == "idle" and self.runner.show is not None and self._ready(stamp):
            if self.resume_step is not None:
                self._apply(self.runner.goto(self.resume_step, stamp), tick)
                log.info("resumed show %s at step %d", self.runner.show.name, self.resume_step)
            else:
                self._apply(self.runner.start(stamp), tick)
        # Robots on a stale pose (or lost for up to lost_goal_after) keep their goal and stand
        # still: static obstacles at their last known pose; lost for longer, they have no goal
        # (still static obstacles there); never-seen robots have no pose at all. Unidentified
        # robots are disks everyone avoids alone.
        active = self.loss.active(stamp)
        fresh = self.fresh(stamp)
        self.held += int(np.count_nonzero(active & ~fresh))
        self._warn_late(stamp)
        moving = self.moving_obstacles(stamp, fresh)
        # a lost robot stands somewhere on its coast path: goals made now keep clear of all of
        # it, not only of its coasted pose (docs/architecture.md section 13)
        lost_path = self.coast_paths(fresh, among=~active)
        # less any on a fresh robot (that robot itself)
        ghosts = np.vstack([self.remembered_clear(stamp), self.standing_clear(stamp)])
        clear = [ghosts[_far_from(ghosts, self.poses[fresh, :2], self.robot.radius)]]
        if lost_path is not None:
            clear.append(lost_path[0])
        keep_clear = np.vstack(clear)
        cmds = self.planner.step(
            self.poses,
            stamp,
            active=active,
            fresh=fresh,
            moving=moving,
            keep_clear=keep_clear if keep_clear.shape[0] else None,
            goal_motion=self.runner.goal_motion,
            # lost robots turn on the spot now and then to be seen again, but only while poses
            # come in and others are seen: a dead camera (pose_timeout) or a tracker that
            # lags behind stops every robot
            search=self.loss.search(stamp) if self.valid.any() and active.any() else None,
        )
        step = self.runner.step if self.runner.state in ("moving", "holding") else NO_STEP
        clock = (self.runner.anim_start, self.runner.anim_end)
        # the step waits for robots lost and searched for (not failed ones) while poses come in
        awaited = None
        if self.valid.any():
            awaited = self.loss.awaited(stamp) & ~self.planner.failed_mask(self.ids.shape[0])
        change = self.runner.update(
            stamp, cmds.distance, cmds.goal_index >= 0, awaited, clearing=self.planner.clearing
        )
        if change is None and clock != (self.runner.anim_start, self.runner.anim_end):
            self._publish_animation()
        self.node.publish(
            self.node.keys.cmd,
            CommandsMsg(tick, stamp, self.ids, cmds.v, cmds.w, cmds.leds),
        )
        self._publish_goals(tick, stamp, step, cmds)  # the step these commands were made for
        if change is not None:
            self._apply(change, tick)
        self.tick_ms = (time.perf_counter() - t0) * 1e3
        self.ticks += 1
        self.last_commands = cmds  # the tick's output, for diagnosis (scripts/)
        return cmds

    def _warn_late(self, stamp: float) -> None:
        """Poses that arrive later than ``stale_after`` after their frames hold every robot,
        tick after tick, though each is seen: counted in ``late_ticks``; said once per 10 s
        (a replayed recording on a machine loaded past its cores lagged 0.5 s for minutes)."""
        if self.first_stamp is None:
            return
        lag = stamp - self.last_stamp
        if lag <= self.stale_after:
            return
        self.late_ticks += 1
        if stamp - self._late_warned >= 10.0:
            self._late_warned = stamp
            log.warning(
                "poses are %.2f s old at the tick (stale_after %.2f s): every robot stands "
                "still; the camera or tracker is late or has stopped (%d such ticks so far)",
                lag, self.stale_after, self.late_ticks,
            )  # fmt: skip

    def _ready(self, stamp: float) -> bool:
        if self.ever_locked.all():
            return True
        waited = 0.0 if self.first_stamp is None else stamp - self.first_stamp
        return waited >= self.start_timeout and self.ever_locked.any()

    def _read_state(self, show: Show | None) -> int | None:
        if self.state_path is None or show is None or not self.state_path.exists():
            return None
        try:
            state = json.loads(self.state_path.read_text())
            step = int(state["step"])
        except (OSError, ValueError, KeyError, TypeError) as e:
            log.warning(
                "%s: unreadable planner state, starting the show afresh: %s", self.state_path, e
            )
            return None
        if state.get("show") != show.name or not 0 <= step < len(show.steps):
            return None
        return step

    def _write_state(self) -> None:
        if self.state_path is None or self.runner.show is None:
            return
        state = {
            "show": self.runner.show.name,
            "step": self.runner.step,
            "state": self.runner.state,
        }
        tmp = self.state_path.with_suffix(".tmp")
        tmp.write_text(json.dumps(state))
        tmp.replace(self.state_path)  # atomic: a crash never leaves half a file

    def _apply(self, change, tick: int) -> None:
        self.planner.set_patterns(self.runner.patterns())
        self._write_state()
        log.info("show %s: step %d (%s)", self.runner.state, change.step, change.reason)
        outlines = tuple(pattern_outline(p) for p in self.runner.patterns())
        self.node.publish(
            self.node.keys.patterns,
            PatternsMsg(tick, change.step if change.step >= 0 else NO_STEP, outlines),
        )
        self.node.publish(self.node.keys.show_state, self.status(message=change.reason))

    def _publish_animation(self) -> None:
        """The animation clock of a dynamic step started or ended: the show state says when
        (``animate <start s>`` / ``animated <start s> <end s>``), so the measurement listener
        knows the animation time of every tick (docs/architecture.md section 12)."""
        r = self.runner
        if r.anim_end is None:
            message = f"animate {r.anim_start!r}"
        else:
            message = f"animated {r.anim_start!r} {r.anim_end!r}"
        self.node.publish(self.node.keys.show_state, self.status(message=message))

    def _publish_goals(self, tick: int, stamp: float, step: int, cmds: Commands) -> None:
        goals = self.planner.goals
        if step != NO_STEP and goals is not None:
            positions, colors, pattern = goals.positions, goals.colors, goals.pattern
            if self.planner.goal_positions is not None:
                positions = self.planner.goal_positions  # moving goals of a dynamic step
            assignment = cmds.goal_index
        else:
            step = NO_STEP
            positions = np.zeros((0, 2))
            colors = np.zeros((0, 3), np.uint8)
            pattern = np.zeros(0, np.int64)
            assignment = np.full(self.ids.shape[0], -1)
        self.node.publish(
            self.node.keys.goals,
            GoalsMsg(tick, stamp, step, positions, colors, pattern, self.ids, assignment),
        )

    # ----------------------------------------------------------------------------- operator
    def on_show_request(self, req: ShowRequest) -> ShowReply:
        t = self.last_stamp
        message = ""
        ok = True
        try:
            if req.command == "next":
                self._apply(self.runner.next(t), self.tick)
            elif req.command == "goto":
                self._apply(self.runner.goto(req.step, t), self.tick)
            elif req.command == "stop":
                self.runner.stop()
                self.planner.stop()
                self.stop_now()
                self.node.publish(self.node.keys.show_state, self.status(message="stop"))
            elif req.command == "load":
                if self.load_show is None:
                    raise ValueError("this planner cannot load shows")
                loaded = self.load_show(req.text)
                self.planner.set_obstacles(loaded.obstacle_polygons)
                self._apply(self.runner.load(loaded, t), self.tick)
        except ValueError as e:  # includes ConfigError: a bad show text
            ok = False
            message = str(e)
        return self.status(ok=ok, message=message)

    def stop_now(self) -> None:
        """Operator stop: publish zero commands at once, not at the next tick."""
        n = self.ids.shape[0]
        zeros = np.zeros(n)
        leds = np.zeros((n, 3, 3, 3), np.uint8)
        self.node.publish(
            self.node.keys.cmd,
            CommandsMsg(self.tick, self.last_stamp, self.ids, zeros, zeros, leds),
        )

    def status(self, *, ok: bool = True, message: str = "") -> ShowReply:
        r = self.runner
        return ShowReply(
            ok=ok,
            state=r.state,
            show="" if r.show is None else r.show.name,
            step=r.step if r.state in ("moving", "holding", "stopped") else NO_STEP,
            steps=0 if r.show is None else len(r.show.steps),
            step_name=r.step_name,
            message=message,
        )


_OUT_PASSES = 3  # a tracker disk inside a fresh robot is moved out at most this many times
_OUT_TOLERANCE = 1e-4  # m: overlaps below this are touching (the moved disks' round-off)


def _far_from(points: np.ndarray, others: np.ndarray, within: float) -> np.ndarray:
    """(k,) bool: the rows of ``points`` (k, 2) m farther than ``within`` m from every row of
    ``others`` (j, 2)."""
    if points.shape[0] == 0 or others.shape[0] == 0:
        return np.ones(points.shape[0], bool)
    d = np.linalg.norm(points[:, None, :] - others[None, :, :], axis=2)
    return d.min(axis=1) > within


def pattern_outline(pattern) -> PatternOutline:
    """A pattern's boundary for the monitor: filled shapes as closed rings, lines open (a
    closed polyline repeats its first point, so it draws closed either way)."""
    lines = tuple(pattern.outline())
    return PatternOutline(pattern.color, lines, (not pattern.is_line,) * len(lines))

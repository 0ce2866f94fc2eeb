"""Lockstep on simulated time over the real bus (docs/architecture.md section 7).

Protocol of one control tick k (period dt, sim time t_k = k dt):

1. the simulator advances the world to t_k and publishes the camera frames (or poses) of that
   interval; the last one has frame number f_k;
2. it publishes ``ClockMsg(tick=k, time=t_k, control_period=dt, frame=f_k)`` on ``clock``;
3. it waits (:class:`LockstepBarrier`) for ``CommandsMsg`` with ``tick == k`` on ``cmd``, at most
   ``timeout`` seconds of wall time; a tick whose commands do not come in time is counted as
   missed and the simulator goes on (the robots keep their last commands, their firmware
   watchdog stops them after 0.5 s of sim time without a valid one);
4. it applies the commands over [t_k, t_k+1) and, with ``--realtime``, sleeps until wall time
   catches up with sim time (:class:`Pacer`); without it the run goes as fast as the nodes answer.

The responder (the planner node) answers tick k once it has poses of frame >= f_k, i.e. once the
tracker has seen the last frame before the tick: :class:`TickGate` does that bookkeeping, in any
arrival order of clock and poses. Because every tick's inputs are fixed by the sim (not by the
wall clock), a run is reproducible for a seed as long as no tick is missed.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from swarmstage.messages import ClockMsg, CommandsMsg
from swarmstage.node import Node


@dataclass
class LockstepStats:
    """What the barrier saw: ticks waited for, answered in time, missed (timeout), commands that
    came after their tick was given up (late) or twice (duplicate); wall wait per tick, s."""

    ticks: int = 0
    answered: int = 0
    missed: int = 0
    late: int = 0
    duplicate: int = 0
    wait_total: float = 0.0
    wait_max: float = 0.0


class LockstepBarrier:
    """Sim side: wait for the commands of a given tick.

    Subscribes the node to ``key`` (default ``node.keys.cmd``); :meth:`wait` runs the node's
    inbox on the calling thread (so other handlers of the sim node keep running) until the
    commands of the tick arrive or ``timeout`` seconds pass."""

    def __init__(self, node: Node, *, timeout: float = 1.0, key: str | None = None) -> None:
        if not timeout > 0:
            raise ValueError(f"timeout must be > 0 s, got {timeout}")
        self.node = node
        self.timeout = timeout
        self.stats = LockstepStats()
        self._pending: dict[int, CommandsMsg] = {}
        self._done_below = 0  # every tick < this has been waited for already
        node.subscribe(key or node.keys.cmd, CommandsMsg, self._on_commands)

    def _on_commands(self, msg: CommandsMsg) -> None:
        if msg.tick < self._done_below:
            self.stats.late += 1
        elif msg.tick in self._pending:
            self.stats.duplicate += 1
        else:
            self._pending[msg.tick] = msg

    def has(self, tick: int) -> bool:
        """The commands of ``tick`` have arrived (and are not consumed yet)."""
        return tick in self._pending

    def wait(self, tick: int, timeout: float | None = None) -> CommandsMsg | None:
        """The commands of ``tick``, or None when they did not come within the timeout
        (``timeout`` overrides the barrier's, e.g. 0 while no responder is alive)."""
        start = time.monotonic()
        limit = self.timeout if timeout is None else timeout
        self.node.spin_until(lambda: tick in self._pending, limit)
        waited = time.monotonic() - start
        msg = self._pending.pop(tick, None)
        for old in [k for k in self._pending if k < tick]:
            del self._pending[old]
            self.stats.late += 1
        self._done_below = max(self._done_below, tick + 1)
        s = self.stats
        s.ticks += 1
        s.wait_total += waited
        s.wait_max = max(s.wait_max, waited)
        if msg is None:
            s.missed += 1
        else:
            s.answered += 1
        return msg


class Pacer:
    """Wall-clock pacing of simulated time: with ``realtime`` each :meth:`wait_until` sleeps until
    ``sim_time / speed`` wall seconds have passed since the first call; without it, no-op."""

    def __init__(self, *, realtime: bool = False, speed: float = 1.0) -> None:
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.realtime = realtime
        self.speed = speed
        self._origin: tuple[float, float] | None = None  # (wall, sim) at the first call
        self.behind = 0.0  # the largest lag behind the wall clock seen, s

    def wait_until(self, sim_time: float) -> None:
        now = time.monotonic()
        if self._origin is None:
            self._origin = (now, sim_time)
            return
        if not self.realtime:
            return
        wall0, sim0 = self._origin
        target = wall0 + (sim_time - sim0) / self.speed
        if target > now:
            time.sleep(target - now)
        else:
            self.behind = max(self.behind, now - target)


class LockstepClock:
    """Sim side driver of steps 2-4: ``commands = clock.step(frame)`` publishes the clock tick,
    waits for its commands (None when missed) and paces; ``tick`` and ``time`` advance by one
    control period per call."""

    def __init__(
        self,
        node: Node,
        *,
        control_period: float,
        timeout: float = 1.0,
        realtime: bool = False,
        start_tick: int = 0,
    ) -> None:
        if not control_period > 0:
            raise ValueError(f"control_period must be > 0 s, got {control_period}")
        self.node = node
        self.control_period = control_period
        self.barrier = LockstepBarrier(node, timeout=timeout)
        self.pacer = Pacer(realtime=realtime)
        self.tick = start_tick
        node.advertise(node.keys.clock)

    def wait_for_responder(self, timeout: float = 5.0) -> bool:
        """Block until a subscriber of the clock exists (call before the first step, so the
        first ticks are not missed while the responder's subscription propagates)."""
        return self.node.wait_matched(self.node.keys.clock, timeout)

    @property
    def time(self) -> float:
        """Sim time of the next tick, s."""
        return self.tick * self.control_period

    def step(
        self,
        frame: int = 0,
        timeout: float | None = None,
        while_waiting: Callable[[], None] | None = None,
    ) -> CommandsMsg | None:
        """Publish the clock tick (the last frame ``frame``), then wait for its commands;
        ``while_waiting()`` is called once in between (work that needs no commands: the
        simulator lays its next frames' backgrounds while the planner computes)."""
        t = self.time
        self.pacer.wait_until(t)
        self.node.publish(self.node.keys.clock, ClockMsg(self.tick, t, self.control_period, frame))
        if while_waiting is not None:
            while_waiting()
        commands = self.barrier.wait(self.tick, timeout)
        self.tick += 1
        return commands

    @property
    def stats(self) -> LockstepStats:
        return self.barrier.stats


class TickGate:
    """Responder side: which clock tick to answer now.

    Feed it every ClockMsg (:meth:`on_clock`) and the frame number of every PosesMsg it uses
    (:meth:`on_frame`); :meth:`due` returns the newest tick whose frame has been seen and that was
    not answered yet (once), else None. Ticks overtaken by a newer one before they became due
    are skipped (counted in ``skipped``): the sim has given up on them anyway."""

    def __init__(self) -> None:
        from swarmstage.security.guards import ClockGuard

        self._clock: ClockMsg | None = None
        self._frame = -1
        self._answered = -1
        self.skipped = 0
        # a clock no honest simulator sends (backwards, jumping, times of 1e300 or -5 s) is
        # refused before it can wedge the lockstep (docs/bus.md "What the nodes refuse")
        self.guard = ClockGuard("planner: clock")

    @property
    def refused(self) -> int:
        """Clock ticks refused by the guard."""
        return self.guard.refused.total

    def on_clock(self, msg: ClockMsg) -> None:
        if not self.guard.check(msg.tick, msg.time, msg.control_period):
            return
        if msg.tick <= self._answered:
            return
        if self._clock is not None and msg.tick > self._clock.tick:
            self.skipped += 1
        if self._clock is None or msg.tick > self._clock.tick:
            self._clock = msg

    def on_frame(self, frame: int) -> None:
        self._frame = max(self._frame, frame)

    def due(self) -> ClockMsg | None:
        clock = self._clock
        if clock is None or self._frame < clock.frame:
            return None
        self._answered = clock.tick
        self._clock = None
        return clock

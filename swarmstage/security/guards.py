"""Well-formed lies: messages with the right layout and values no honest sender sends
(docs/bus.md "Security", "What the nodes refuse"). The access-control policy keeps outsiders
from publishing; these checks keep the nodes safe on an open bus, or from a misconfigured node:

- :class:`ClockGuard`: a control clock that goes backwards, jumps more than ``max_jump``
  periods, changes its period, or whose time disagrees with its tick (a forged tick far ahead
  wedged the lockstep; times of 1e300 or -5 s);
- :class:`PoseGuard`: poses far from physics (a robot farther from its last accepted pose than
  vmax times the time since, plus a margin; stamps or frames going backwards or leaping);
- show states not from the planner's session: checked by the radio's stop tap
  (swarmstage.safety.StopTap) with :func:`source_zid`, against the zenoh id of the session
  that answers the show queryable (:func:`planner_zid`).

Each refusal is counted and logged once per guard and kind (with the count so far); the node
goes on with what it had.
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any

import numpy as np

log = logging.getLogger("swarmstage.bus.guards")
MAX_CLOCK_TIME = 1e9  # s (31 years): a clock time beyond is a lie


class _Refusals:
    """Counts per kind; the first of each kind is logged (once)."""

    def __init__(self, who: str) -> None:
        self.who = who
        self.counts: dict[str, int] = {}

    def __call__(self, kind: str, text: str) -> None:
        first = kind not in self.counts
        self.counts[kind] = self.counts.get(kind, 0) + 1
        if first:
            log.warning("%s: refused %s: %s (counted; logged once)", self.who, kind, text)

    @property
    def total(self) -> int:
        return sum(self.counts.values())


class ClockGuard:
    """Accepts a clock tick only if it follows the ticks accepted before: ``tick`` increases
    by 1..``max_jump``, the period stays the same, ``time`` = the anchor's time + (tick -
    anchor tick) period (within ``tolerance`` s, at least half a period). The first tick
    anchors it. When the ticks refused form a consistent sequence of their own (``confirm``
    in a row, each following the one before) while nothing was accepted for ``stale`` s of
    wall time, they become the anchor: a forged tick that came first does not wedge the
    clock for good (the honest simulator's ticks are consistent, forged jumps are not).
    """

    def __init__(
        self,
        who: str = "clock",
        *,
        max_jump: int = 5,
        tolerance: float = 1e-3,
        confirm: int = 5,
        stale: float = 2.0,
    ) -> None:
        self.max_jump = max_jump
        self.tolerance = tolerance
        self.confirm = confirm
        self.stale = stale
        self.refused = _Refusals(who)
        self._tick: int | None = None
        self._time = 0.0
        self._period = 0.0
        self._accepted_at = -math.inf
        self._candidate: tuple[int, float, float, int] | None = None  # tick, time, period, n

    def _follows(self, tick: int, t: float, period: float, a: tuple) -> str | None:
        """Why (tick, t, period) does not follow anchor ``a`` = (tick, time, period), or None."""
        a_tick, a_time, a_period = a[0], a[1], a[2]
        if abs(period - a_period) > 1e-9 * a_period:
            return "a clock with another period"
        step = tick - a_tick
        if step <= 0:
            return "a clock going backwards"
        if step > self.max_jump:
            return "a clock jumping ahead"
        if abs(t - (a_time + step * a_period)) > max(self.tolerance, 0.5 * a_period):
            return "a clock whose time disagrees with its tick"
        return None

    def check(self, tick: int, t: float, period: float) -> bool:
        """True: an honest next tick (accepted, the new anchor); False: refused (counted)."""
        now = time.monotonic()
        if not (math.isfinite(t) and math.isfinite(period) and period > 0):
            self.refused("a clock with a non-finite time or period", f"tick {tick} time {t}")
            return False
        if not -self.tolerance <= t < MAX_CLOCK_TIME:
            self.refused("a clock time no clock has", f"tick {tick} time {t} s")
            return False
        if self._tick is None:
            return self._accept(tick, t, period, now)
        if tick == self._tick and abs(t - self._time) <= self.tolerance:
            return False  # the same tick again (the simulator repeats its first): not a lie
        why = self._follows(tick, t, period, (self._tick, self._time, self._period))
        if why is None:
            return self._accept(tick, t, period, now)
        c = self._candidate
        n = 1 if c is None or self._follows(tick, t, period, c) is not None else c[3] + 1
        self._candidate = (tick, t, period, n)
        if n >= self.confirm and now - self._accepted_at > self.stale:
            log.warning("%s: clock re-anchored at tick %d", self.refused.who, tick)
            return self._accept(tick, t, period, now)
        self.refused(why, f"tick {tick} time {t} s after tick {self._tick} time {self._time} s")
        return False

    def _accept(self, tick: int, t: float, period: float, now: float) -> bool:
        self._tick, self._time, self._period, self._accepted_at = tick, t, period, now
        self._candidate = None
        return True


class PoseGuard:
    """Refuses poses far from physics (planner side).

    A robot's pose is implausible when it is farther from the robot's last accepted pose than
    ``vmax`` (m/s) times the time since plus ``margin`` m, or outside the arena (``arena_half``,
    plus the margin). A robot that was really moved (picked up, a perturbation) is accepted at
    its new place once ``confirm`` messages in a row agree with each other there (random forged
    positions never do). A message is refused whole when most (at least half, at least
    ``min_robots``) of
    its valid robots are implausible, or when its frame or stamp goes backwards or leaps
    (``max_frames``, ``max_gap`` s) -- unless ``confirm`` messages in a row agree on the new
    count (a restarted camera). A message with a few implausible robots is passed on as it is
    (the tracker re-finds a robot it had wrong; its anchor there is kept until it agrees)."""

    def __init__(
        self,
        vmax: float,
        who: str = "poses",
        *,
        margin: float = 0.05,
        max_gap: float = 30.0,
        max_frames: int = 3000,
        confirm: int = 3,
        min_robots: int = 3,
        arena_half: tuple[float, float] | None = None,
    ) -> None:
        self.vmax = float(vmax)
        self.margin = margin
        self.max_gap = max_gap
        self.max_frames = max_frames
        self.confirm = confirm
        self.min_robots = min_robots
        self.arena_half = None if arena_half is None else np.asarray(arena_half, float)
        self.refused = _Refusals(who)
        self.robots_refused = 0
        self._frame: int | None = None
        self._stamp = 0.0
        self._restart: tuple[int, float, int] | None = None  # frame, stamp, count in a row
        self._last: dict[int, tuple[float, float, float]] = {}  # id -> x, y, stamp accepted
        self._moved: dict[int, tuple[float, float, float, int]] = {}  # id -> x, y, stamp, n

    def _reach(self, dt: np.ndarray | float) -> np.ndarray | float:
        return self.vmax * np.maximum(dt, 0.0) + self.margin

    def _counts_ok(self, frame: int, stamp: float) -> bool:
        if self._frame is None:
            return True
        back = frame <= self._frame or stamp < self._stamp
        leap = frame - self._frame > self.max_frames or stamp - self._stamp > self.max_gap
        if not (back or leap):
            self._restart = None
            return True
        r = self._restart
        if r is not None and 0 < frame - r[0] <= self.max_frames and 0 <= stamp - r[1] <= 5.0:
            self._restart = (frame, stamp, r[2] + 1)
            if r[2] + 1 >= self.confirm:
                self._restart = None
                self._last.clear()
                return True  # the frames really started over (a restarted camera)
        else:
            self._restart = (frame, stamp, 1)
        self.refused(
            "poses whose frame or stamp goes back or leaps",
            f"frame {frame} stamp {stamp} after frame {self._frame} stamp {self._stamp}",
        )
        return False

    def check(self, msg: Any) -> Any:
        """``msg`` (a PosesMsg) as it may be used, or None when it is refused whole."""

        stamp, frame = float(msg.stamp), int(msg.frame)
        if not math.isfinite(stamp):
            self.refused("poses with a non-finite stamp", f"frame {frame}")
            return None
        if not self._counts_ok(frame, stamp):
            return None
        valid = np.asarray(msg.valid, bool).copy()
        ids = msg.ids.astype(np.int64).tolist()
        xy = msg.poses[:, :2]
        bad = np.zeros_like(valid)
        if self.arena_half is not None:
            bad |= valid & np.any(np.abs(xy) > self.arena_half + self.margin, axis=1)
        if self._last:
            prev = np.array([self._last.get(i, (np.nan, np.nan, np.nan)) for i in ids])
            prev = prev.reshape(len(ids), 3)
            known = valid & np.isfinite(prev[:, 0])
            dist = np.hypot(xy[:, 0] - prev[:, 0], xy[:, 1] - prev[:, 1])
            far = known & (dist > self._reach(stamp - prev[:, 2]))
            # a robot really moved: accepted where `confirm` messages in a row agree
            for j in np.flatnonzero(far).tolist():
                i, (x, y) = ids[j], xy[j]
                m = self._moved.get(i)
                if m is not None and math.hypot(x - m[0], y - m[1]) <= self._reach(stamp - m[2]):
                    n = m[3] + 1
                else:
                    n = 1
                self._moved[i] = (float(x), float(y), stamp, n)
                if n >= self.confirm:
                    far[j] = False
                    del self._moved[i]
            bad |= far
        nvalid = int(np.count_nonzero(valid))
        nbad = int(np.count_nonzero(bad))
        if nbad and 2 * nbad >= nvalid and nvalid >= self.min_robots:
            self.refused(
                "poses far from physics",
                f"frame {frame}: {nbad} of {nvalid} robots farther than vmax allows",
            )
            return None
        self._frame, self._stamp = frame, stamp
        self.robots_refused += nbad  # a few robots far: the tracker's business (re-found)
        for i, (x, y), ok, b in zip(ids, xy.tolist(), valid.tolist(), bad.tolist(), strict=True):
            if ok and not b:
                self._last[i] = (x, y, stamp)
        return msg


def source_zid(sample: Any) -> str | None:
    """The zenoh id of the session that published ``sample`` (its source info, which every
    swarmstage Node attaches), or None when the sender attached none."""
    info = getattr(sample, "source_info", None)
    if info is None:
        return None
    try:
        return str(info.source_id.zid)
    except AttributeError:
        return None


def planner_zid(session: Any, show_key: str, timeout: float = 1.0) -> str | None:
    """The zenoh id of the session that answers a "status" request on the show queryable with
    a valid ShowReply (the planner's), or None when none does."""
    from swarmstage.messages import PayloadError, ShowReply, ShowRequest

    try:
        replies = session.get(show_key, payload=ShowRequest("status").encode(), timeout=timeout)
        for reply in replies:
            try:
                ShowReply.decode(reply.ok.payload.to_bytes())
            except (PayloadError, AttributeError, TypeError, ValueError):
                continue
            rid = reply.replier_id
            if rid is not None:
                return str(rid.zid)
    except Exception as e:  # noqa: BLE001 - no planner: nobody to trust
        log.debug("no planner id: %s", e)
    return None

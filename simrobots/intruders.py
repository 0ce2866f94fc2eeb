"""Intruders: disks that walk through the simulated arena (``swarmstage sim --intruder``,
docs/architecture.md section 13), and the referee's count of robots touching an obstacle.

An intruder of radius R moves in a straight line at constant speed from (X0, Y0) at T0 to
(X1, Y1) at T1 (simulated s, arena metres after scaling) and is absent before T0 and after T1.
The simulator publishes the present ones on the obstacles key as a motion-capture system would
(position and velocity), draws them in the camera frames as dark disks and the world's referee
counts robots that touch one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely


@dataclass(frozen=True)
class Intruder:
    """One ``T0:T1:X0,Y0:X1,Y1:R``: times s, positions m, radius m."""

    t0: float
    t1: float
    start: tuple[float, float]
    end: tuple[float, float]
    radius: float

    def __post_init__(self) -> None:
        values = (self.t0, self.t1, *self.start, *self.end, self.radius)
        if not all(math.isfinite(v) for v in values):
            raise ValueError("every number must be finite")
        if self.t0 < 0 or self.t1 <= self.t0:
            raise ValueError(f"need 0 <= T0 < T1, got T0 {self.t0:g}, T1 {self.t1:g}")
        if self.radius <= 0:
            raise ValueError(f"need R > 0 m, got {self.radius:g}")

    @classmethod
    def parse(cls, text: str) -> Intruder:
        """From ``T0:T1:X0,Y0:X1,Y1:R``; ValueError saying what is wrong."""
        parts = text.split(":")
        if len(parts) != 5:
            raise ValueError(f"expected T0:T1:X0,Y0:X1,Y1:R (5 fields), got {len(parts)}")
        try:
            t0, t1 = float(parts[0]), float(parts[1])
            start = tuple(float(v) for v in parts[2].split(","))
            end = tuple(float(v) for v in parts[3].split(","))
            radius = float(parts[4])
        except ValueError:
            raise ValueError("every field must be a number (X,Y pairs comma-separated)") from None
        if len(start) != 2 or len(end) != 2:
            raise ValueError("X0,Y0 and X1,Y1 must be two numbers each")
        return cls(t0, t1, (start[0], start[1]), (end[0], end[1]), radius)

    @property
    def velocity(self) -> np.ndarray:
        """(2,) m/s while present."""
        return (np.asarray(self.end) - np.asarray(self.start)) / (self.t1 - self.t0)


class Intruders:
    """The run's intruders (k of them), evaluated at a time, vectorised."""

    def __init__(self, intruders: Sequence[Intruder] = ()) -> None:
        self.items = tuple(intruders)
        k = len(self.items)
        self.t0 = np.array([i.t0 for i in self.items], np.float64).reshape(k)
        self.t1 = np.array([i.t1 for i in self.items], np.float64).reshape(k)
        self.start = np.array([i.start for i in self.items], np.float64).reshape(k, 2)
        self.end = np.array([i.end for i in self.items], np.float64).reshape(k, 2)
        self.radii = np.array([i.radius for i in self.items], np.float64).reshape(k)
        self.velocities = (self.end - self.start) / np.maximum(self.t1 - self.t0, 1e-12)[:, None]

    def __len__(self) -> int:
        return len(self.items)

    def present(self, t: float) -> np.ndarray:
        """(k,) bool: in the arena at time t s (T0 <= t <= T1)."""
        return (self.t0 <= t + 1e-9) & (t <= self.t1 + 1e-9)

    def positions(self, t: float) -> np.ndarray:
        """(k, 2) m at time t (clamped to the ends outside [T0, T1])."""
        s = np.clip((t - self.t0) / np.maximum(self.t1 - self.t0, 1e-12), 0.0, 1.0)
        return self.start + s[:, None] * (self.end - self.start)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The present intruders at t: (index (m,), positions (m, 2) m, velocities (m, 2) m/s,
        radii (m,) m)."""
        idx = np.flatnonzero(self.present(t))
        return idx, self.positions(t)[idx], self.velocities[idx], self.radii[idx]

    def trace(self, times: np.ndarray) -> np.ndarray:
        """(T, k, 3) x, y, radius at each of ``times`` (T,) s; NaN while absent (the trace key
        ``intruder``)."""
        ts = np.asarray(times, np.float64).reshape(-1)
        out = np.full((ts.shape[0], len(self), 3), np.nan)
        for row, t in enumerate(ts):
            here = self.present(float(t))
            out[row, here, :2] = self.positions(float(t))[here]
            out[row, here, 2] = self.radii[here]
        return out


class ObstacleReferee:
    """Counts robots touching a static obstacle or an intruder (the world's referee for section
    13): ``contacts`` new touching (robot, obstacle) pairs, ``min_clearance`` the smallest gap
    seen between a robot's disc and an obstacle (m; < 0: overlap), per kind.

    An intruder does not react, so one that walks into a robot stopped dead (the world's
    ``alive`` False: a flat battery, a stuck wheel) touches it whatever the planner does: those
    contacts are counted apart, ``intruder_contacts_dead``, and the intruder figures
    (``intruder_contacts``, ``min_intruder_clearance``) are of the robots that can move."""

    def __init__(self, polygons: Sequence[np.ndarray] = (), intruders: Intruders | None = None):
        geoms = [
            shapely.LineString(p) if len(p) == 2 else shapely.Polygon(p)
            for p in (np.asarray(q, np.float64) for q in polygons)
        ]
        self.geoms = np.array(geoms, dtype=object)
        for g in self.geoms:
            shapely.prepare(g)
        self.intruders = intruders or Intruders()
        self.obstacle_contacts = 0
        self.intruder_contacts = 0
        self.intruder_contacts_dead = 0
        self.min_obstacle_clearance = np.inf
        self.min_intruder_clearance = np.inf
        self._touching_obstacle: set[tuple[int, int]] = set()
        self._touching_intruder: set[tuple[int, int]] = set()
        self._touching_dead: set[tuple[int, int]] = set()

    @property
    def active(self) -> bool:
        return bool(self.geoms.size or len(self.intruders))

    def check(
        self,
        t: float,
        positions: np.ndarray,
        radii: np.ndarray,
        movable: np.ndarray | None = None,
    ) -> None:
        """One sub-step: positions (n, 2) m, radii (n,) m at time t s; movable (n,) bool, the
        robots that can move (None: all)."""
        xy = np.asarray(positions, np.float64).reshape(-1, 2)
        can = np.ones(xy.shape[0], bool) if movable is None else np.asarray(movable, bool)
        if self.geoms.size:
            pts = shapely.points(xy)
            # distance to a polygon is 0 inside it: a robot inside overlaps by its radius at least
            d = shapely.distance(self.geoms[:, None], pts[None, :])  # (m, n)
            gap = d - radii[None, :]
            self.min_obstacle_clearance = min(self.min_obstacle_clearance, float(gap.min()))
            now = {(int(i), int(o)) for o, i in zip(*np.nonzero(gap < 0.0), strict=True)}
            self.obstacle_contacts += len(now - self._touching_obstacle)
            self._touching_obstacle = now
        if len(self.intruders):
            idx, pos, _, rad = self.intruders.at(t)
            if idx.size:
                d = np.linalg.norm(xy[:, None, :] - pos[None, :, :], axis=2)
                gap = d - radii[:, None] - rad[None, :]
                if can.any():
                    least = float(gap[can].min())
                    self.min_intruder_clearance = min(self.min_intruder_clearance, least)
                touch = {(int(i), int(idx[k])) for i, k in zip(*np.nonzero(gap < 0.0), strict=True)}
            else:
                touch = set()
            now = {p for p in touch if can[p[0]]}
            dead = touch - now
            self.intruder_contacts += len(now - self._touching_intruder)
            self.intruder_contacts_dead += len(dead - self._touching_dead)
            self._touching_intruder = now
            self._touching_dead = dead

    def summary(self) -> dict[str, float | int | None]:
        def fin(x: float) -> float | None:
            return None if not math.isfinite(x) else float(x)

        return {
            "obstacle_contacts": self.obstacle_contacts,
            "intruder_contacts": self.intruder_contacts,
            "intruder_contacts_dead": self.intruder_contacts_dead,
            "min_obstacle_clearance": fin(self.min_obstacle_clearance),
            "min_intruder_clearance": fin(self.min_intruder_clearance),
        }

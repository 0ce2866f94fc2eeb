"""Holonomic ORCA (van den Berg, Guy, Lin, Manocha), equivalent to RVO2's
Agent::computeNewVelocity, with RVO2's polygon obstacles and with moving obstacles that do not
react; one compiled loop over the robots (planner.orca_kernel, numba, cached on disk).

Layouts: positions, velocities, preferred (n, 2) in m and m/s; radii (n,) m. Neighbours of a
robot are the ``max_neighbors`` nearest other robots strictly closer than ``neighbor_dist``
(RVO2's rangeSq = neighborDist^2 test), in ascending distance, as RVO2's insertion sort leaves
them (equal distances: lower index first). Their half-planes are therefore in the same order as
RVO2's orcaLines_. Obstacle half-planes come first (RVO2's obstacle lines: hard, never relaxed by
the 3-D program), then those of the moving obstacles, then those of the robots.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner import orca_kernel as K
from planner.obstacles import (
    MovingObstacles,
    ObstacleSet,
    as_moving,
    as_obstacle_set,
)

__all__ = [
    "MovingObstacles",
    "Neighbours",
    "ObstacleSet",
    "find_neighbours",
    "orca_lines",
    "orca_velocities",
]


@dataclass(frozen=True)
class Neighbours:
    """Neighbour table: index (n, m) int64 (n where the slot is empty), valid (n, m) bool,
    dist (n, m) centre distance in m (inf where empty)."""

    index: np.ndarray
    valid: np.ndarray
    dist: np.ndarray

    @property
    def count(self) -> np.ndarray:
        """(n,) int64: neighbours per robot (they fill the first slots)."""
        return self.valid.sum(axis=1).astype(np.int64)


def _f64(a: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    return np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=np.float64), shape))


def _check_finite(**arrays: np.ndarray) -> None:
    for name, a in arrays.items():
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be finite")


def find_neighbours(
    positions: np.ndarray, neighbor_dist: float, max_neighbors: int, tree: object = None
) -> Neighbours:
    """The max_neighbors nearest other robots within neighbor_dist, ascending distance.

    positions (n, 2) m, finite. (``tree`` is accepted for compatibility and ignored: the search
    is a compiled uniform grid.)"""
    pos = _f64(positions, np.shape(positions))
    n = pos.shape[0]
    m = max(int(max_neighbors), 0)
    _check_finite(positions=pos)
    idx = np.empty((n, m), np.int64)
    d2 = np.empty((n, m))
    cnt = np.empty(n, np.int64)
    K.neighbour_table(pos.reshape(n, 2), float(neighbor_dist), m, idx, d2, cnt)
    valid = np.arange(m)[None, :] < cnt[:, None]
    return Neighbours(idx, valid, np.sqrt(d2))


def _table(nb: Neighbours) -> tuple[np.ndarray, np.ndarray]:
    """(index with empty slots clamped to 0, count) for the kernels."""
    count = np.ascontiguousarray(nb.count)
    return np.ascontiguousarray(np.where(nb.valid, nb.index, 0)), count


def orca_lines(
    positions: np.ndarray,
    velocities: np.ndarray,
    radii: np.ndarray,
    *,
    tau: float,
    dt: float,
    neighbor_dist: float,
    max_neighbors: int,
    static: np.ndarray | None = None,
    neighbours: Neighbours | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ORCA half-planes of every robot against its neighbouring robots.

    Returns (point (n, m, 2), direction (n, m, 2), valid (n, m)) with m = max_neighbors, in
    RVO2's line convention (feasible side to the left of the direction). Against a neighbour in
    the ``static`` mask (n,) bool the robot takes the full avoidance effort u instead of u/2, and
    the neighbour's velocity is taken as zero (a failed robot does not move).
    ``tau``: time horizon, s; ``dt``: control period, s (the collision branch, as in RVO2).
    """
    pos = _f64(positions, np.shape(positions)).reshape(-1, 2)
    n = pos.shape[0]
    rad = _f64(radii, (n,))
    st = np.zeros(n, bool) if static is None else np.ascontiguousarray(static, dtype=bool)
    vel = np.ascontiguousarray(np.where(st[:, None], 0.0, _f64(velocities, (n, 2))))
    nb = neighbours or find_neighbours(pos, neighbor_dist, max_neighbors)
    idx, cnt = _table(nb)
    m = idx.shape[1]
    point = np.empty((n, m, 2))
    direction = np.empty((n, m, 2))
    K.agent_lines_table(pos, vel, rad, st, idx, cnt, float(tau), float(dt), point, direction)
    return point, direction, nb.valid


def obstacle_args(obstacles: ObstacleSet) -> tuple:
    """An ObstacleSet's arrays in the order the kernels take them."""
    o = obstacles
    return (
        o.point,
        o.next,
        o.prev,
        o.direction,
        o.convex,
        o.node_vertex,
        o.node_left,
        o.node_right,
    )


def orca_velocities(
    positions: np.ndarray,
    velocities: np.ndarray,
    preferred: np.ndarray,
    radii: np.ndarray,
    *,
    max_speed: float | np.ndarray,
    tau: float,
    dt: float,
    neighbor_dist: float,
    max_neighbors: int,
    static: np.ndarray | None = None,
    obstacles: ObstacleSet | Sequence[np.ndarray] = (),
    time_horizon_obstacle: float = 2.0,
    moving: MovingObstacles | tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """New holonomic velocities (n, 2), m/s: RVO2's computeNewVelocity for every robot.

    positions (n, 2) m; velocities (n, 2) m/s (current, i.e. last step's new velocities);
    preferred (n, 2) m/s; radii (n,) m; max_speed m/s (scalar or (n,)); tau time horizon, s;
    dt control period, s; neighbor_dist m; max_neighbors count; static (n,) bool optional:
    robots that do not react (output 0), avoided by the others with full responsibility.
    obstacles: an ObstacleSet or a sequence of (k, 2) counter-clockwise vertex arrays (2 points
    = a wall), avoided with RVO2's obstacle half-planes over ``time_horizon_obstacle`` s, among
    the edges closer than time_horizon_obstacle * max_speed + radius (RVO2's range).
    moving: discs that do not react (MovingObstacles or (positions (k, 2), velocities (k, 2),
    radii (k,))): every robot closer than neighbor_dist to one takes the whole avoidance.
    """
    pos = np.asarray(positions, dtype=np.float64)
    n = pos.shape[0]
    pref = np.asarray(preferred, dtype=np.float64)
    for name, a in (("positions", pos), ("velocities", velocities), ("preferred", pref)):
        if np.shape(a) != (n, 2):
            raise ValueError(f"{name} must have shape ({n}, 2), got {np.shape(a)}")
    if not (tau > 0 and dt > 0):
        raise ValueError(f"need tau > 0 and dt > 0 (got tau={tau}, dt={dt})")
    if not time_horizon_obstacle > 0:
        raise ValueError(f"need time_horizon_obstacle > 0 (got {time_horizon_obstacle})")
    pos = _f64(pos, (n, 2))
    pref = _f64(pref, (n, 2))
    vel = _f64(velocities, (n, 2))
    rad = _f64(radii, (n,))
    speed = _f64(max_speed, (n,))
    _check_finite(positions=pos, velocities=vel, preferred=pref, radii=rad, max_speed=speed)
    st = np.zeros(n, bool) if static is None else np.ascontiguousarray(static, dtype=bool)
    if st.shape != (n,):
        raise ValueError(f"static must have shape ({n},), got {st.shape}")
    vel = np.ascontiguousarray(np.where(st[:, None], 0.0, vel))
    mov = as_moving(moving)
    result = np.empty((n, 2))
    fallback = np.empty(n, bool)
    K.orca_all(
        pos,
        vel,
        pref,
        rad,
        speed,
        st,
        float(tau),
        float(dt),
        float(neighbor_dist),
        int(max_neighbors),
        *obstacle_args(as_obstacle_set(obstacles)),
        float(time_horizon_obstacle),
        mov.positions,
        mov.velocities,
        mov.radii,
        result,
        fallback,
    )
    return result

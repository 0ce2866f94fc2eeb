"""Tracking a holonomic velocity with a differential-drive robot
(NH-ORCA, docs/architecture.md section 3.4).

Model. The robot starts at the origin heading along +x; the holonomic reference moves at
constant v_H = |v_H| e_theta, theta in (-pi, pi] the angle from the heading to v_H. The robot
drives an arc at constant (v, w) until its heading reaches theta, at t_a = |theta| / |w|
(t_a = T_o when the controls below are not saturated, t_a = |theta| / w_lim > T_o when they
are: the robot is then "not aligned at T_o" and the error keeps growing until t_a), and from
then on drives straight at |v_H|, parallel to the reference, so the distance stays constant.
The tracking error is the distance at t_a; for the controls of this module it is also the
largest distance over the whole trajectory (tests check it against a dense simulation).

Closed forms (with T = t_a, w = theta / T):
  arc end point = chord of length v T sinc(theta/2) at angle theta/2, sinc(x) = sin(x)/x;
  best arc speed v* = |v_H| (theta/2) / tan(theta/2), giving error |v_H| T |sin(theta/2)|;
  with v clamped to v_c < v*: error^2 = (|v_H| T)^2 + L^2 - 2 |v_H| T L cos(theta/2),
  L = v_c T sinc(theta/2).

Limits. v_lim = robot.linear_speed_limit (min(vmax, wheel limit)); w_lim =
min(wmax, 2 max_wheel_speed / lw) (for the e-puck 4.907 rad/s < wmax 4.96 rad/s, the raw wmax
would saturate a wheel). Controls: w = sign(theta) min(|theta|/T_o, w_lim),
v = clamp(v*, 0, v_lim - |w| lw/2), so both wheel rim speeds stay within max_wheel_speed.
Forward driving only (v >= 0).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Protocol

import numpy as np


class RobotLike(Protocol):
    """The RobotType attributes this module and NH-ORCA use (units as in planner.robot)."""

    wheel_base: float
    max_angular_speed: float
    max_tracking_error: float
    orientation_time: float
    time_horizon: float
    neighbor_dist: float
    max_neighbors: int
    diameter: float

    @property
    def radius(self) -> float: ...

    @property
    def max_wheel_speed(self) -> float: ...

    @property
    def linear_speed_limit(self) -> float: ...


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles (rad) to (-pi, pi]."""
    a = np.asarray(a, dtype=np.float64)
    w = np.mod(a + np.pi, 2.0 * np.pi) - np.pi
    return np.where(w == -np.pi, np.pi, w)


def angular_limit(robot: RobotLike) -> float:
    """w_lim = min(wmax, 2 max_wheel_speed / lw), rad/s: turning in place at w_lim puts the
    wheels exactly at their limit."""
    return min(robot.max_angular_speed, 2.0 * robot.max_wheel_speed / robot.wheel_base)


def _cot_ratio(theta: np.ndarray) -> np.ndarray:
    """(theta/2) / tan(theta/2), -> 1 at 0, 0 at +-pi."""
    h = 0.5 * np.abs(np.asarray(theta, dtype=np.float64))
    small = h < 1e-6
    t = np.tan(np.where(small, 1.0, h))
    out = np.where(small, 1.0 - h * h / 3.0, h / np.where(t == 0.0, 1.0, t))
    return np.maximum(out, 0.0)


def _sinc_half(theta: np.ndarray) -> np.ndarray:
    """sin(theta/2) / (theta/2), -> 1 at 0."""
    h = 0.5 * np.abs(np.asarray(theta, dtype=np.float64))
    small = h < 1e-6
    return np.where(small, 1.0 - h * h / 6.0, np.sin(h) / np.where(small, 1.0, h))


def arc_speed(speed_h: np.ndarray, theta: np.ndarray, T_o: float | None = None) -> np.ndarray:  # noqa: N803
    """Optimal arc speed v* = |v_H| (theta/2)/tan(theta/2), m/s (-> |v_H| at theta = 0).

    It does not depend on the arc duration (T_o is accepted for symmetry with the other
    functions): the chord direction is theta/2 whatever the duration.
    """
    return np.asarray(speed_h, dtype=np.float64) * _cot_ratio(theta)


def tracking_error(
    speed_h: np.ndarray,
    theta: np.ndarray,
    v: np.ndarray,
    w: np.ndarray,
    T_o: float,  # noqa: N803
) -> np.ndarray:
    """Distance (m) between the holonomic point and the robot once the robot is aligned.

    speed_h |v_H| m/s, theta rad, v m/s, w rad/s (broadcast together), T_o s. The robot keeps
    (v, w) until its heading reaches theta at t_a = |theta|/|w| (T_o when theta == 0), then both
    move in parallel at |v_H|. inf when the robot never aligns (w == 0 or turning the wrong
    way while theta != 0).
    """
    V, th, v, w = np.broadcast_arrays(
        *(np.asarray(a, dtype=np.float64) for a in (speed_h, theta, v, w))
    )
    straight = th == 0.0
    never = ~straight & ((w == 0.0) | (np.sign(w) != np.sign(th)))
    t_a = np.where(straight, T_o, np.abs(th) / np.where(w == 0.0, 1.0, np.abs(w)))
    # Robot position at t_a: chord v t_a sinc(theta/2) at angle theta/2 (straight if theta=0).
    chord = v * t_a * _sinc_half(th)
    rx, ry = chord * np.cos(0.5 * th), chord * np.sin(0.5 * th)
    hx, hy = V * t_a * np.cos(th), V * t_a * np.sin(th)
    err = np.hypot(hx - rx, hy - ry)
    return np.where(never, np.inf, err)


def controls(
    v_h: np.ndarray, heading: np.ndarray, robot: RobotLike
) -> tuple[np.ndarray, np.ndarray]:
    """Unicycle controls tracking the holonomic velocities v_h (n, 2) m/s from headings (n,) rad.

    Returns (v (n,) m/s >= 0, w (n,) rad/s) with both wheel rim speeds |v +- w lw/2| <=
    robot.max_wheel_speed. A zero v_h gives v = w = 0.
    """
    v_h = np.asarray(v_h, dtype=np.float64)
    speed = np.hypot(v_h[:, 0], v_h[:, 1])
    moving = speed > 1e-12
    theta = np.where(moving, wrap_angle(np.arctan2(v_h[:, 1], v_h[:, 0]) - heading), 0.0)
    w_lim = angular_limit(robot)
    w = np.sign(theta) * np.minimum(np.abs(theta) / robot.orientation_time, w_lim)
    v_cap = np.maximum(robot.linear_speed_limit - np.abs(w) * 0.5 * robot.wheel_base, 0.0)
    v = np.clip(arc_speed(speed, theta), 0.0, v_cap)
    return v, w


def alignment_time(theta: np.ndarray, robot: RobotLike) -> np.ndarray:
    """t_a = max(T_o, |theta| / w_lim), s: when the controls above bring the heading to theta."""
    return np.maximum(robot.orientation_time, np.abs(theta) / angular_limit(robot))


def max_trackable_speed(theta: np.ndarray, eps: np.ndarray, robot: RobotLike) -> np.ndarray:
    """Largest |v_H| (m/s) in direction theta (rad, from the heading) that the controls above
    track within eps (m), capped at v_lim. theta and eps broadcast together.

    Unclamped (v* <= v_c): error = V T |sin(theta/2)|, so V <= eps / (T |sin(theta/2)|).
    Clamped (V > V_c = v_c / ((theta/2)/tan(theta/2))): the error is the quadratic above in V,
    increasing there; its larger root is the limit.
    """
    th = np.abs(wrap_angle(theta))
    eps = np.maximum(np.asarray(eps, dtype=np.float64), 0.0)
    th, eps = np.broadcast_arrays(th, eps)
    v_lim = robot.linear_speed_limit
    T = alignment_time(th, robot)
    w = th / T
    v_c = np.maximum(v_lim - w * 0.5 * robot.wheel_base, 0.0)
    s = np.sin(0.5 * th)
    c = np.cos(0.5 * th)
    cr = _cot_ratio(th)
    with np.errstate(divide="ignore", invalid="ignore"):
        v_free = np.where(s > 0.0, eps / (T * s), np.inf)
        v_switch = np.where(cr > 0.0, v_c / cr, np.inf)
    L = v_c * T * _sinc_half(th)
    disc = eps * eps - (L * s) ** 2
    v_clamped = (L * c + np.sqrt(np.maximum(disc, 0.0))) / T
    # disc < 0 cannot happen in the clamped branch (the error at V_c is already <= eps there).
    out = np.where(v_free <= v_switch, v_free, v_clamped)
    return np.minimum(out, v_lim)


# ---------------------------------------------------------------------------------------------
# P_AHV: a convex polygon inside the trackable set.

EPS_GRID_SIZE = 41  # polygons precomputed for eps = linspace(0, eps_max, EPS_GRID_SIZE)


def _poly_area(pts: np.ndarray) -> float:
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _radial_extent(poly: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Distance from the origin to the boundary of the convex polygon (CCW, origin inside)
    along the directions psi: min over edges of h_e / (n_e . u)."""
    a = poly
    b = np.roll(poly, -1, axis=0)
    e = b - a
    nrm = np.stack([e[:, 1], -e[:, 0]], axis=1)  # outward normals of a CCW polygon
    h = np.einsum("ij,ij->i", nrm, a)  # > 0 when the origin is inside
    u = np.stack([np.cos(psi), np.sin(psi)], axis=1)
    proj = u @ nrm.T  # (S, E)
    with np.errstate(divide="ignore"):
        t = np.where(proj > 1e-15, h[None, :] / proj, np.inf)
    return t.min(axis=1)


def _drop_to(poly: np.ndarray, vertices: int) -> np.ndarray:
    """Keep `vertices` vertices of a convex CCW polygon, dropping each time the vertex whose
    removal loses the least area (a subset of a convex polygon's vertices stays convex and
    inside it)."""
    pts = poly
    while pts.shape[0] > vertices:
        prv, nxt = np.roll(pts, 1, axis=0), np.roll(pts, -1, axis=0)
        tri = np.abs(
            (pts[:, 0] - prv[:, 0]) * (nxt[:, 1] - prv[:, 1])
            - (pts[:, 1] - prv[:, 1]) * (nxt[:, 0] - prv[:, 0])
        )
        pts = np.delete(pts, int(np.argmin(tri)), axis=0)
    while pts.shape[0] < vertices:  # pad tiny polygons by repeating a vertex (zero-length edge)
        pts = np.vstack([pts, pts[-1:]])
    return pts


def _convex_inside(eps: float, robot: RobotLike, vertices: int, samples: int = 360) -> np.ndarray:
    """A convex CCW polygon (vertices, 2) in the robot frame, inside S_AHV(eps), origin inside.

    Convex hull of the sampled closed-form boundary, reduced to `vertices` vertices; where an
    edge still leaves S_AHV (S_AHV is not exactly convex) both its ends are pulled in radially,
    repeated; a final uniform scale by the worst remaining ratio (times 1 - 1e-4) guarantees
    containment on a 60x finer direction grid that includes the kinks.
    """
    from scipy.spatial import ConvexHull

    psi = np.linspace(-np.pi, np.pi, samples, endpoint=False)
    r = max_trackable_speed(psi, eps, robot)
    pts = np.stack([r * np.cos(psi), r * np.sin(psi)], axis=1)
    poly = _drop_to(pts[ConvexHull(pts).vertices], vertices)
    # The boundary has kinks (e.g. where the turn saturates, |theta| = w_lim T_o, the set dents
    # inwards): check containment on a fine grid plus those angles exactly.
    kink = min(angular_limit(robot) * robot.orientation_time, np.pi)
    fine = np.concatenate(
        [np.linspace(-np.pi, np.pi, 60 * samples, endpoint=False), [kink, -kink, np.pi]]
    )
    r_fine = max_trackable_speed(fine, eps, robot)
    for _ in range(30):
        ratio = r_fine / _radial_extent(poly, fine)
        if ratio.min() >= 1.0:
            break
        ang = np.arctan2(poly[:, 1], poly[:, 0])
        span = np.mod(np.roll(ang, -1) - ang, 2 * np.pi)
        rel = np.mod(fine[None, :] - ang[:, None], 2 * np.pi)
        worst = np.where(rel <= span[:, None], ratio[None, :], np.inf).min(axis=1)
        factor = np.minimum(1.0, worst)  # per edge e = (vertex e, vertex e+1)
        poly = poly * np.minimum(factor, np.roll(factor, 1))[:, None]
        hull = ConvexHull(poly)  # shrinking may leave a vertex reflex: re-take the hull
        poly = _drop_to(poly[hull.vertices], vertices) if hull.vertices.size < vertices else poly
    ratio = float((r_fine / _radial_extent(poly, fine)).min())
    return poly * min(1.0, ratio) * (1.0 - 1e-4)


def _compute_table(robot_key: tuple, vertices: int) -> tuple[np.ndarray, np.ndarray]:
    robot = _KeyRobot(*robot_key)
    grid = np.linspace(0.0, robot.max_tracking_error, EPS_GRID_SIZE)
    polys = np.stack([_convex_inside(float(e), robot, vertices) for e in grid[1:]])
    return grid[1:], polys


def _table_file(robot_key: tuple, vertices: int):
    """Where the table of a robot type is kept between runs (beside the compiled kernels'
    cache, in this package's __pycache__): named by a hash of the robot key, the vertex count,
    the grid size and this module's source, so any change recomputes it."""
    import hashlib
    from pathlib import Path

    here = Path(__file__)
    digest = hashlib.sha256(
        repr((robot_key, vertices, EPS_GRID_SIZE)).encode() + here.read_bytes()
    ).hexdigest()[:20]
    return here.parent / "__pycache__" / f"ahv_table_{digest}.npy"


@lru_cache(maxsize=16)
def _table(robot_key: tuple, vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """(grid, polygons), computed once per robot type (seconds: hundreds of convex hulls and
    containment checks) and kept on disk; an unreadable or unwritable cache only costs time."""
    try:
        path = _table_file(robot_key, vertices)
        data = np.load(path)
        if data.shape == (EPS_GRID_SIZE - 1, vertices * 2 + 1):
            return data[:, 0].copy(), data[:, 1:].reshape(-1, vertices, 2).copy()
    except (OSError, ValueError):
        pass
    grid, polys = _compute_table(robot_key, vertices)
    try:
        import os
        import tempfile

        path.parent.mkdir(exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, suffix=".npy", delete=False) as f:
            np.save(f, np.column_stack([grid, polys.reshape(grid.size, -1)]))
        os.replace(f.name, path)  # atomic: parallel test workers may write it at once
    except OSError:
        pass
    return grid, polys


class _KeyRobot:
    """The hashable subset of a robot type that the trackable set depends on."""

    def __init__(self, lw, wmax, wheel, vlim, eps_max, t_o):
        self.wheel_base = lw
        self.max_angular_speed = wmax
        self.max_wheel_speed = wheel
        self.linear_speed_limit = vlim
        self.max_tracking_error = eps_max
        self.orientation_time = t_o


def _key(robot: RobotLike) -> tuple:
    return (
        float(robot.wheel_base),
        float(robot.max_angular_speed),
        float(robot.max_wheel_speed),
        float(robot.linear_speed_limit),
        float(robot.max_tracking_error),
        float(robot.orientation_time),
    )


@dataclass(frozen=True)
class PolygonTable:
    """The precomputed P_AHV polygons of one robot type, robot frame (heading +x).

    grid (G,) m: the eps values; vertices (G, K, 2) m/s, CCW; edge_dir (G, K, 2): unit
    direction of the edge from vertex k to k+1 ((1, 0) for a zero-length edge);
    edge_len (G, K) m/s: its length. A rotation keeps the unit directions and the lengths, a
    scale (eps below the grid) the directions: what the compiled NH-ORCA kernel uses instead of
    normalising every edge of every robot's polygon on every tick.
    """

    grid: np.ndarray
    vertices: np.ndarray
    edge_dir: np.ndarray
    edge_len: np.ndarray


@lru_cache(maxsize=16)
def _polygon_table(robot_key: tuple, vertices: int) -> PolygonTable:
    grid, polys = _table(robot_key, vertices)
    e = np.roll(polys, -1, axis=1) - polys
    length = np.hypot(e[..., 0], e[..., 1])
    ok = length > 0.0
    direction = np.where(ok[..., None], e / np.where(ok, length, 1.0)[..., None], [1.0, 0.0])
    arrays = [np.ascontiguousarray(a, dtype=np.float64) for a in (grid, polys, direction, length)]
    for a in arrays:
        a.setflags(write=False)
    return PolygonTable(*arrays)


def polygon_table(robot: RobotLike, *, vertices: int = 16) -> PolygonTable:
    """The precomputed P_AHV table that trackable_polygon_local looks robots up in (cached
    per robot type and vertex count)."""
    return _polygon_table(_key(robot), int(vertices))


def trackable_polygon_local(eps: np.ndarray, robot: RobotLike, *, vertices: int = 16) -> np.ndarray:
    """P_AHV in the robot frame (heading +x): (n, vertices, 2) m/s, CCW, convex.

    Polygons are precomputed for a grid g_1 < ... < g_N = eps_max (EPS_GRID_SIZE - 1 steps) and
    each robot gets the one of the largest g_k <= its eps: S_AHV grows with eps, so the polygon
    stays inside S_AHV(eps). Below g_1 it gets P(g_1) scaled by eps / g_1: the trackable set
    satisfies S(lambda eps) >= lambda S(eps) for lambda <= 1 (the largest trackable speed is at
    least proportional to eps; checked numerically in the tests), so that is inside too, and
    eps = 0 gives the single point 0 (stand still).
    """
    grid, polys = _table(_key(robot), int(vertices))
    eps = np.maximum(np.asarray(eps, dtype=np.float64), 0.0)
    k = np.clip(np.searchsorted(grid, eps, side="right") - 1, 0, grid.size - 1)
    scale = np.where(eps < grid[0], eps / grid[0], 1.0)
    return polys[k] * scale[..., None, None]


def trackable_polygon(
    heading: np.ndarray, eps: np.ndarray, robot: RobotLike, *, vertices: int = 16
) -> np.ndarray:
    """P_AHV in the arena frame: (n, vertices, 2) m/s, convex, CCW, containing the origin,
    contained in the set of holonomic velocities the robot tracks within eps (n,) m from its
    heading (n,) rad."""
    heading = np.asarray(heading, dtype=np.float64)
    local = trackable_polygon_local(np.broadcast_to(eps, heading.shape), robot, vertices=vertices)
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    x, y = local[..., 0], local[..., 1]
    return np.stack([c * x - s * y, s * x + c * y], axis=-1)


def polygon_lines(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Half-planes (RVO2 convention, inside = left) of CCW polygons (n, K, 2):
    (point (n, K, 2), direction (n, K, 2), valid (n, K)); zero-length edges are invalid."""
    nxt = np.roll(poly, -1, axis=1)
    e = nxt - poly
    length = np.hypot(e[..., 0], e[..., 1])
    valid = length > 1e-12
    direction = e / np.where(valid, length, 1.0)[..., None]
    direction = np.where(valid[..., None], direction, np.array([1.0, 0.0]))
    return poly, direction, valid

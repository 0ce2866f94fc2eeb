"""NH-ORCA (Alonso-Mora et al. 2010; seed paper eqs. 6-7): reciprocal collision avoidance for
differential-drive robots, one compiled loop over the robots (planner.orca_kernel).

Per robot i: eps_i = eps_max, shrunk so that r_i + r_j + 2 eps <= |p_i - p_j| for its
neighbours, and to half its gap to an obstacle edge or a moving obstacle (tracking within
eps_i it cannot reach them); holonomic ORCA half-planes from the neighbours' positions and
last collision-free holonomic velocities, radii r + eps_max (default; r + eps_i with
margin="eps"), RVO2's obstacle half-planes with the same enlarged radius, and the half-planes of
moving obstacles (full responsibility); intersected with P_AHV (the convex polygon of holonomic
velocities it tracks within eps_i). Obstacle lines and the edges of P_AHV are hard lines (RVO2's
obstacle-line role); v_cf = argmin ||v - v_pref|| by the 2-D LP, on failure the 3-D LP keeping
them hard; then the unicycle controls of planner.tracking.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner import orca_kernel as K
from planner.control import SETTLE_TRACKING_ERROR, SMOOTH_TRACKING_ERROR, settle_controls
from planner.obstacles import MovingObstacles, ObstacleSet, as_moving, as_obstacle_set
from planner.orca import Neighbours, obstacle_args
from planner.tracking import RobotLike, angular_limit, polygon_table


@dataclass(frozen=True)
class NHOrcaResult:
    """One NH-ORCA step for n robots.

    holonomic (n, 2) m/s: v_cf, the collision-free holonomic velocity (pass it back as
    ``velocities`` next tick). v (n,) m/s, w (n,) rad/s: the unicycle controls.
    eps (n,) m: the tracking-error bound used for each robot.
    fallback (n,) bool: the 2-D LP was infeasible and the 3-D LP (least violation) was used.
    backward (n,) bool: settling robots that drive backwards (v < 0; see ``settle``).
    """

    holonomic: np.ndarray
    v: np.ndarray
    w: np.ndarray
    eps: np.ndarray
    fallback: np.ndarray
    backward: np.ndarray | None = None


def tracking_bounds(
    positions: np.ndarray,
    radii: np.ndarray,
    neighbours: Neighbours,
    eps_max: float,
    *,
    obstacles: ObstacleSet | Sequence[np.ndarray] = (),
    moving: MovingObstacles | None = None,
) -> np.ndarray:
    """eps_i = clip(min(eps_max, min_j (|p_i - p_j| - r_i - r_j) / 2, half the gap to every
    obstacle edge and moving obstacle it does not overlap), 0), m, over the neighbour table
    (n, m). Symmetric between robots, so r_i + r_j + eps_i + eps_j <= |p_i - p_j|
    (planner.orca_kernel.tracking_eps says why half of an obstacle gap)."""
    pos = np.ascontiguousarray(positions, dtype=np.float64).reshape(-1, 2)
    n = pos.shape[0]
    obst = as_obstacle_set(obstacles)
    mov = as_moving(moving)
    idx = np.ascontiguousarray(np.where(neighbours.valid, neighbours.index, 0))
    d2 = np.ascontiguousarray(np.where(neighbours.valid, neighbours.dist, np.inf) ** 2)
    eps = np.empty(n)
    K.tracking_eps(
        pos,
        np.ascontiguousarray(np.broadcast_to(np.asarray(radii, dtype=np.float64), (n,))),
        idx,
        d2,
        np.ascontiguousarray(neighbours.count),
        float(eps_max),
        obst.point,
        obst.next,
        mov.positions,
        mov.radii,
        eps,
    )
    return eps


def nh_orca(
    poses: np.ndarray,
    velocities: np.ndarray,
    preferred: np.ndarray,
    robot: RobotLike,
    *,
    dt: float,
    static: np.ndarray | None = None,
    vertices: int = 16,
    margin: str = "eps_max",
    obstacles: ObstacleSet | Sequence[np.ndarray] = (),
    time_horizon_obstacle: float = 2.0,
    moving: MovingObstacles | tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    settle: np.ndarray | None = None,
    backward: np.ndarray | None = None,
    smooth_turns: bool = False,
) -> NHOrcaResult:
    """One NH-ORCA step.

    poses (n, 3) [x m, y m, theta rad]; velocities (n, 2) m/s: the last v_cf of every robot
    (zeros at start); preferred (n, 2) m/s; robot: RobotType-like; dt: control period, s;
    static (n,) bool optional: failed robots (v = w = 0, v_cf = 0), avoided by the others with
    full responsibility; vertices: vertex count of P_AHV.
    margin: what enlarges the ORCA radii. "eps_max" (default, the seed paper's wording of
    eq. 6): r + eps_max, so robots keep eps_max of clearance each and are pushed apart (RVO2's
    collision branch) when closer, while P_AHV uses the shrunk eps_i. "eps": r + eps_i (the
    enlarged discs then touch whenever eps_i is limited by a neighbour). See docs/control.md
    for the swap statistics behind the default.
    obstacles: static polygons (ObstacleSet or (k, 2) CCW vertex arrays), RVO2's obstacle
    half-planes with the enlarged radius over time_horizon_obstacle s, kept hard.
    moving: discs that do not react (planner.orca.orca_velocities), enlarged radius too.
    settle: (n,) bool optional: robots near their goals, whose small v_cf are tracked by the
    settling law (planner.control.settle_controls: forwards or backwards, the turn slowed down
    until the tracking error is eps_i, no more), not by turning at full rate; backward (n,)
    bool: the result's ``backward`` of the last tick (direction hysteresis). Settling robots
    spend at most SETTLE_TRACKING_ERROR. smooth_turns: every other robot too turns by the
    settling law's rate (forwards only, spending min(eps_i, SMOOTH_TRACKING_ERROR)): small
    heading errors, the pose noise's, turn it at a few hundredths of a rad/s instead of
    theta / T_o.
    """
    if margin not in ("eps_max", "eps"):
        raise ValueError(f"margin must be 'eps_max' or 'eps', got {margin!r}")
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 2 or poses.shape[1] != 3:
        raise ValueError(f"poses must have shape (n, 3), got {poses.shape}")
    if not time_horizon_obstacle > 0:
        raise ValueError(f"need time_horizon_obstacle > 0 (got {time_horizon_obstacle})")
    n = poses.shape[0]
    vel = np.ascontiguousarray(np.asarray(velocities, dtype=np.float64).reshape(n, 2))
    pref = np.ascontiguousarray(np.asarray(preferred, dtype=np.float64).reshape(n, 2))
    pos = np.ascontiguousarray(poses[:, :2])
    heading = np.ascontiguousarray(poses[:, 2])
    for name, a in (("poses", poses), ("velocities", vel), ("preferred", pref)):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be finite")
    st = np.zeros(n, bool) if static is None else np.ascontiguousarray(static, dtype=bool)
    st = st.reshape(n)
    vel = np.ascontiguousarray(np.where(st[:, None], 0.0, vel))
    mov = as_moving(moving)
    table = polygon_table(robot, vertices=vertices)
    result = np.empty((n, 2))
    v = np.empty(n)
    w = np.empty(n)
    eps = np.empty(n)
    fallback = np.empty(n, bool)
    K.nh_all(
        pos,
        heading,
        vel,
        pref,
        float(robot.radius),
        float(robot.max_tracking_error),
        margin == "eps",
        float(robot.linear_speed_limit),
        st,
        float(robot.time_horizon),
        float(dt),
        float(robot.neighbor_dist),
        int(robot.max_neighbors),
        *obstacle_args(as_obstacle_set(obstacles)),
        float(time_horizon_obstacle),
        mov.positions,
        mov.velocities,
        mov.radii,
        table.grid,
        table.vertices,
        table.edge_dir,
        table.edge_len,
        float(robot.orientation_time),
        float(angular_limit(robot)),
        float(robot.wheel_base),
        result,
        v,
        w,
        eps,
        fallback,
    )
    back = np.zeros(n, bool)
    if settle is not None or smooth_turns:
        near = np.zeros(n, bool) if settle is None else np.asarray(settle, bool).reshape(n)
        near &= ~st
        v, w, back = settle_controls(
            result,
            heading,
            eps,
            v,
            w,
            ~st if smooth_turns else near,
            orientation_time=float(robot.orientation_time),
            angular_limit=float(angular_limit(robot)),
            speed_limit=float(robot.linear_speed_limit),
            wheel_base=float(robot.wheel_base),
            backward=backward,
            budget=np.where(near, SETTLE_TRACKING_ERROR, np.minimum(eps, SMOOTH_TRACKING_ERROR)),
            reverse=near,
        )
    return NHOrcaResult(holonomic=result, v=v, w=w, eps=eps, fallback=fallback, backward=back)


def bench_scene(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A random crowd at realistic density for benchmarks: robots on a jittered 0.2 m grid
    (centre distance >= 0.1 m > 0.09 m diameter), random headings, last velocities up to
    0.1 m/s, preferred velocities of 0.12 m/s in random directions.

    Returns (poses (n, 3), velocities (n, 2), preferred (n, 2))."""
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    gx, gy = np.meshgrid(np.arange(side), np.arange(side))
    grid = np.stack([gx.ravel(), gy.ravel()], axis=1)[:n].astype(np.float64)
    pos = (grid - 0.5 * (side - 1)) * 0.2 + rng.uniform(-0.05, 0.05, (n, 2))
    heading = rng.uniform(-np.pi, np.pi, n)
    ang = rng.uniform(-np.pi, np.pi, n)
    speed = rng.uniform(0.0, 0.1, n)
    vel = np.stack([speed * np.cos(ang), speed * np.sin(ang)], axis=1)
    ang2 = rng.uniform(-np.pi, np.pi, n)
    pref = 0.12 * np.stack([np.cos(ang2), np.sin(ang2)], axis=1)
    return np.column_stack([pos, heading]), vel, pref


def warm_up(robot: RobotLike) -> float:
    """Load (or, on a fresh install, compile) the avoidance kernels and the robot type's P_AHV
    table now rather than on the first control tick: one NH-ORCA and one ORCA call on two
    robots, an obstacle and a moving disc. Returns the seconds it took (ms once warm)."""
    import time

    from planner.orca import orca_velocities

    t0 = time.perf_counter()
    poses = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, np.pi]])
    pref = np.array([[0.1, 0.0], [-0.1, 0.0]])
    box = [np.array([[0.1, 0.2], [0.2, 0.2], [0.2, 0.3], [0.1, 0.3]])]
    disc = (np.array([[0.0, -0.3]]), np.array([[0.0, 0.1]]), np.array([0.05]))
    nh_orca(poses, np.zeros((2, 2)), pref, robot, dt=0.1, obstacles=box, moving=disc)
    orca_velocities(
        poses[:, :2],
        np.zeros((2, 2)),
        pref,
        np.full(2, float(robot.radius)),
        max_speed=float(robot.linear_speed_limit),
        tau=float(robot.time_horizon),
        dt=0.1,
        neighbor_dist=float(robot.neighbor_dist),
        max_neighbors=int(robot.max_neighbors),
        obstacles=box,
        moving=disc,
    )
    return time.perf_counter() - t0

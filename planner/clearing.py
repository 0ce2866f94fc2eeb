"""Clearing the way for a moving obstacle: the robots on its path ahead part as a group
(docs/control.md, "Clearing the way"; docs/architecture.md section 3).

A moving obstacle (a person, a cart, an intruder) does not react, and NH-ORCA gives every robot
full responsibility for it -- but only within its time horizon, one tick at a time, and a robot
inside a held formation can only go where its neighbours make room. Reciprocal ORCA passes
that room on one neighbour per tick at half effort, so a dense formation parts too late and too
slowly: a disc at 60-80 % of the robots' top speed walked into a held disk of robots in 5 to 8
of 40 crossings (scripts/intruder_crowd.py), and in campaign episode 6.

So the planner looks further ahead than NH-ORCA. Each moving obstacle faster than
MIN_SPEED sweeps a *corridor*: along its velocity, from its centre to a touch beyond where it
will be in LOOKAHEAD s; half width w = r_o + r + 2 eps_max + MARGIN. Every robot in the
corridor, or in a band of BAND_ROWS rows of neighbours beside it (they must move first), gets
v_pref away from the corridor's axis, on its own side of it: eq. 5 towards the band's outer
edge, at most Vp. The robots part as a group, early; NH-ORCA still runs on every one of them
(no contact is traded for the way). Once the obstacle's centre has passed it (it walks away),
or out of every corridor, a robot heads home by eq. 5 as before. (Two rows and a release a
touch behind the centre held a ring's robots aside for 26 s of a slow crossing: campaign
episode 115 timed out.)

All arrays are batched over the n robots in the planner's order; positions in m, velocities
in m/s.
"""

from __future__ import annotations

import numpy as np

LOOKAHEAD = 4.0  # s: how far ahead along its velocity a moving obstacle's corridor reaches
MIN_SPEED = 0.01  # m/s: slower obstacles (an anonymous robot's noise) sweep no corridor
MARGIN = 0.02  # m: clearance kept beyond touching the obstacle, on top of 2 eps_max
BAND_ROWS = 1  # rows of neighbours (2 r + eps_max each) beside the corridor that move with it


def clear_the_way(
    positions: np.ndarray,
    obstacle_positions: np.ndarray,
    obstacle_velocities: np.ndarray,
    obstacle_radii: np.ndarray,
    *,
    radius: float,
    eps_max: float,
    vp: float,
    ka: float,
    lookahead: float = LOOKAHEAD,
    min_speed: float = MIN_SPEED,
    margin: float = MARGIN,
    band_rows: int = BAND_ROWS,
) -> tuple[np.ndarray, np.ndarray]:
    """Preferred velocities for the robots in a moving obstacle's way (module docstring).

    Args:
        positions: (n, 2) robot positions, m.
        obstacle_positions, obstacle_velocities: (k, 2) m and m/s; obstacle_radii (k,) m.
        radius: robot radius r, m. eps_max: the largest tracking error, m. vp: preferred
            speed Vp, m/s. ka: slowdown distance Ka, m (eq. 5's gain is Vp / Ka).

    Returns:
        (v_pref (n, 2) m/s, clearing (n,) bool): the robots that clear the way, and their
        preferred velocity (zero elsewhere). A robot in two corridors takes the nearer
        obstacle's.
    """
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    n = positions.shape[0]
    v_pref = np.zeros((n, 2))
    clearing = np.zeros(n, dtype=bool)
    pos = np.asarray(obstacle_positions, dtype=np.float64).reshape(-1, 2)
    vel = np.asarray(obstacle_velocities, dtype=np.float64).reshape(-1, 2)
    rad = np.asarray(obstacle_radii, dtype=np.float64).reshape(-1)
    speed = np.hypot(vel[:, 0], vel[:, 1])
    fast = speed > min_speed
    if n == 0 or not fast.any():
        return v_pref, clearing
    pos, vel, rad, speed = pos[fast], vel[fast], rad[fast], speed[fast]
    ahead_dir = vel / speed[:, None]  # (k, 2)
    side_dir = np.column_stack([-ahead_dir[:, 1], ahead_dir[:, 0]])
    rel = positions[:, None, :] - pos[None]  # (n, k, 2)
    along = np.einsum("nkd,kd->nk", rel, ahead_dir)
    lateral = np.einsum("nkd,kd->nk", rel, side_dir)
    touch = rad + radius  # (k,) centre distance at contact
    half_width = touch + 2.0 * eps_max + margin  # (k,) the corridor
    band = band_rows * (2.0 * radius + eps_max)  # m: the rows of neighbours beside it
    reach = speed * lookahead + touch  # (k,) m ahead of the obstacle's centre
    # once the obstacle's centre has passed a robot it walks away from it: NH-ORCA alone
    inside = (along > 0.0) & (along < reach[None])
    inside &= np.abs(lateral) < (half_width + band)[None]
    if not inside.any():
        return v_pref, clearing
    # the nearest obstacle's corridor decides (a robot between two parts from the nearer)
    dist = np.where(inside, np.hypot(along, lateral), np.inf)
    j = np.argmin(dist, axis=1)
    clearing = np.isfinite(dist[np.arange(n), j])
    rows = np.flatnonzero(clearing)
    jj = j[rows]
    lat = lateral[rows, jj]
    # on the robot's own side; one on the axis goes to the side its position breaks the tie to
    side = np.where(lat >= 0.0, 1.0, -1.0)
    to_edge = half_width[jj] + band - np.abs(lat)  # m, > 0 inside
    speed_out = np.minimum(vp, (vp / ka) * to_edge)
    v_pref[rows] = (side * speed_out)[:, None] * side_dir[jj]
    return v_pref, clearing

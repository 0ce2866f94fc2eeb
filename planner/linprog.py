"""RVO2's 2-D and 3-D linear programs (van den Berg et al.), compiled with numba.

A line is a point and a unit direction in RVO2's convention: the feasible side is to the LEFT of
the direction, i.e. velocity x satisfies det(direction, point - x) <= 0. The compiled programs
(``lp1``, ``lp2``, ``lp3``) work on one robot's lines held in a (cap, 4) float64 buffer, rows
[point_x, point_y, direction_x, direction_y], the first ``count`` rows in use; they are RVO2's
linearProgram1/2/3 line for line (RVO2 computes in float32, these in float64), and the ORCA and
NH-ORCA kernels (planner.orca_kernel) call them per robot.

``solve_lp2`` / ``solve_lp3`` are the batched entry points for arrays of lines: (n, m, 2) points
and directions with a (n, m) ``valid`` mask (invalid slots are skipped exactly as if the line
were absent), one compiled loop over the robots.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

RVO_EPSILON = 1e-5  # RVO2's parallel-line threshold on det(d_i, d_j)


@njit(cache=True, inline="always")
def _det(ax, ay, bx, by):
    return ax * by - ay * bx


@njit(cache=True)
def lp1(lines, line_no, radius, opt_x, opt_y, direction_opt):
    """RVO2 linearProgram1: optimise on line ``line_no`` subject to lines 0..line_no-1 and the
    disc of ``radius``. Returns (ok, x, y); (x, y) is meaningless where not ok."""
    px = lines[line_no, 0]
    py = lines[line_no, 1]
    dx = lines[line_no, 2]
    dy = lines[line_no, 3]
    dot = px * dx + py * dy
    disc = dot * dot + radius * radius - (px * px + py * py)
    if disc < 0.0:
        return False, 0.0, 0.0
    sq = math.sqrt(disc)
    t_left = -dot - sq
    t_right = -dot + sq
    for i in range(line_no):
        qx = lines[i, 0]
        qy = lines[i, 1]
        ex = lines[i, 2]
        ey = lines[i, 3]
        denom = _det(dx, dy, ex, ey)
        numer = _det(ex, ey, px - qx, py - qy)
        if abs(denom) <= RVO_EPSILON:
            if numer < 0.0:
                return False, 0.0, 0.0
            continue
        t = numer / denom
        if denom >= 0.0:
            t_right = min(t_right, t)
        else:
            t_left = max(t_left, t)
        if t_left > t_right:
            return False, 0.0, 0.0
    if direction_opt:
        t = t_right if opt_x * dx + opt_y * dy > 0.0 else t_left
    else:
        t = dx * (opt_x - px) + dy * (opt_y - py)
        if t < t_left:
            t = t_left
        elif t > t_right:
            t = t_right
    return True, px + t * dx, py + t * dy


@njit(cache=True)
def lp2(lines, count, radius, opt_x, opt_y, direction_opt, result):
    """RVO2 linearProgram2 over lines[:count]: the point of the disc and the half-planes
    closest to opt (or furthest along the unit vector opt with ``direction_opt``), written to
    ``result`` (2,). Returns count where feasible, else the line it failed on (``result`` then
    holds the optimum of the lines before it)."""
    if direction_opt:
        result[0] = opt_x * radius
        result[1] = opt_y * radius
    elif opt_x * opt_x + opt_y * opt_y > radius * radius:
        norm = math.sqrt(opt_x * opt_x + opt_y * opt_y)
        result[0] = opt_x / norm * radius
        result[1] = opt_y / norm * radius
    else:
        result[0] = opt_x
        result[1] = opt_y
    for i in range(count):
        if _det(lines[i, 2], lines[i, 3], lines[i, 0] - result[0], lines[i, 1] - result[1]) > 0.0:
            ok, x, y = lp1(lines, i, radius, opt_x, opt_y, direction_opt)
            if not ok:
                return i
            result[0] = x
            result[1] = y
    return count


@njit(cache=True)
def lp3(lines, count, num_hard, begin, radius, result, proj):
    """RVO2 linearProgram3: from line ``begin`` (where lp2 failed) on, the velocity that
    minimises the largest violation of the soft lines (rows >= num_hard) keeping the hard ones
    (rows < num_hard: obstacles, the kinematic polygon) satisfied. ``proj`` is a scratch buffer
    of at least ``count`` rows. Updates ``result`` (2,) in place."""
    distance = 0.0
    tmp = np.empty(2)
    for i in range(begin, count):
        pix = lines[i, 0]
        piy = lines[i, 1]
        dix = lines[i, 2]
        diy = lines[i, 3]
        if _det(dix, diy, pix - result[0], piy - result[1]) > distance:
            for j in range(num_hard):
                proj[j, 0] = lines[j, 0]
                proj[j, 1] = lines[j, 1]
                proj[j, 2] = lines[j, 2]
                proj[j, 3] = lines[j, 3]
            k = num_hard
            for j in range(num_hard, i):
                pjx = lines[j, 0]
                pjy = lines[j, 1]
                djx = lines[j, 2]
                djy = lines[j, 3]
                determinant = _det(dix, diy, djx, djy)
                if abs(determinant) <= RVO_EPSILON:
                    if dix * djx + diy * djy > 0.0:
                        continue  # same direction: line j is implied
                    qx = 0.5 * (pix + pjx)
                    qy = 0.5 * (piy + pjy)
                else:
                    s = _det(djx, djy, pix - pjx, piy - pjy) / determinant
                    qx = pix + s * dix
                    qy = piy + s * diy
                nx = djx - dix
                ny = djy - diy
                nlen = math.hypot(nx, ny)
                if nlen > 0.0:
                    nx /= nlen
                    ny /= nlen
                proj[k, 0] = qx
                proj[k, 1] = qy
                proj[k, 2] = nx
                proj[k, 3] = ny
                k += 1
            tmp[0] = result[0]
            tmp[1] = result[1]
            if lp2(proj, k, radius, -diy, dix, True, result) < k:
                # Float round-off only (the current result is feasible by construction):
                # keep the previous result, as RVO2 does.
                result[0] = tmp[0]
                result[1] = tmp[1]
            distance = _det(dix, diy, pix - result[0], piy - result[1])


# ---------------------------------------------------------------------------------------------
# Batched entry points on (n, m, 2) line arrays with a validity mask.


@njit(cache=True)
def _gather(point, direction, valid, k, lines, slot):
    """Copy robot k's valid lines into ``lines``, their slot numbers into ``slot``."""
    c = 0
    for j in range(valid.shape[1]):
        if valid[k, j]:
            lines[c, 0] = point[k, j, 0]
            lines[c, 1] = point[k, j, 1]
            lines[c, 2] = direction[k, j, 0]
            lines[c, 3] = direction[k, j, 1]
            slot[c] = j
            c += 1
    return c


@njit(cache=True)
def _lp2_batch(point, direction, valid, pref, radius, direction_opt, result, fail):
    n, m = valid.shape
    lines = np.empty((m, 4))
    slot = np.empty(m, np.int64)
    res = np.empty(2)
    for k in range(n):
        c = _gather(point, direction, valid, k, lines, slot)
        f = lp2(lines, c, radius[k], pref[k, 0], pref[k, 1], direction_opt, res)
        result[k, 0] = res[0]
        result[k, 1] = res[1]
        fail[k] = m if f == c else slot[f]


@njit(cache=True)
def _lp3_batch(point, direction, valid, num_hard, fail, result, radius):
    n, m = valid.shape
    lines = np.empty((m, 4))
    proj = np.empty((m, 4))
    slot = np.empty(m, np.int64)
    res = np.empty(2)
    for k in range(n):
        if fail[k] >= m:
            continue
        c = _gather(point, direction, valid, k, lines, slot)
        hard = 0
        begin = c
        for q in range(c):
            if slot[q] < num_hard[k]:
                hard += 1
            if slot[q] == fail[k]:
                begin = q
        res[0] = result[k, 0]
        res[1] = result[k, 1]
        lp3(lines, c, hard, begin, radius[k], res, proj)
        result[k, 0] = res[0]
        result[k, 1] = res[1]


def solve_lp2(
    lines_point: np.ndarray,
    lines_dir: np.ndarray,
    valid: np.ndarray,
    pref: np.ndarray,
    radius: np.ndarray | float,
    *,
    direction_opt: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """RVO2 linearProgram2 for n robots: the point of the speed disc and of all half-planes
    closest to ``pref`` (or, with ``direction_opt``, furthest along the unit vector ``pref``).

    lines_point, lines_dir: (n, m, 2); valid: (n, m) bool; pref: (n, 2) m/s;
    radius: (n,) or scalar speed-disc radius, m/s.
    Returns (result (n, 2), fail_index (n,) int64). fail_index is m where the program is
    feasible; otherwise the slot of the line on which it failed, and result is the optimum
    of lines 0..fail_index-1 (what RVO2 hands to linearProgram3).
    """
    valid = np.ascontiguousarray(valid, dtype=bool)
    n, m = valid.shape
    radius = np.ascontiguousarray(np.broadcast_to(np.asarray(radius, dtype=np.float64), (n,)))
    result = np.empty((n, 2))
    fail = np.empty(n, dtype=np.int64)
    _lp2_batch(
        np.ascontiguousarray(lines_point, dtype=np.float64).reshape(n, m, 2),
        np.ascontiguousarray(lines_dir, dtype=np.float64).reshape(n, m, 2),
        valid,
        np.ascontiguousarray(pref, dtype=np.float64).reshape(n, 2),
        radius,
        bool(direction_opt),
        result,
        fail,
    )
    return result, fail


def solve_lp3(
    lines_point: np.ndarray,
    lines_dir: np.ndarray,
    valid: np.ndarray,
    num_hard: np.ndarray | int,
    fail_index: np.ndarray,
    result: np.ndarray,
    radius: np.ndarray | float,
) -> np.ndarray:
    """RVO2 linearProgram3: where the 2-D program failed, the velocity that minimises the
    largest violation of the soft lines while keeping the hard lines (slots < num_hard, RVO2's
    obstacle lines; here also the kinematic polygon of NH-ORCA) satisfied.

    lines_*, valid as in solve_lp2; num_hard: (n,) int or scalar, hard lines occupy the first
    slots (or an (n, m) bool mask of such a prefix); fail_index, result: the output of
    solve_lp2; radius: (n,) or scalar, m/s.
    Returns (n, 2): result unchanged where fail_index == m.
    """
    valid = np.ascontiguousarray(valid, dtype=bool)
    n, m = valid.shape
    radius = np.ascontiguousarray(np.broadcast_to(np.asarray(radius, dtype=np.float64), (n,)))
    num_hard = np.asarray(num_hard)
    if num_hard.dtype == bool:  # a hard mask (n, m): must mark a prefix of the slots
        hard_mask = np.broadcast_to(num_hard, (n, m))
        num_hard = hard_mask.sum(axis=1)
        if not np.array_equal(hard_mask, np.arange(m)[None, :] < num_hard[:, None]):
            raise ValueError("hard lines must occupy the first slots (RVO2's obstacle lines)")
    num_hard = np.ascontiguousarray(np.broadcast_to(num_hard.astype(np.int64), (n,)))
    out = np.array(result, dtype=np.float64).reshape(n, 2)
    _lp3_batch(
        np.ascontiguousarray(lines_point, dtype=np.float64).reshape(n, m, 2),
        np.ascontiguousarray(lines_dir, dtype=np.float64).reshape(n, m, 2),
        valid,
        num_hard,
        np.ascontiguousarray(fail_index, dtype=np.int64).reshape(n),
        out,
        radius,
    )
    return out

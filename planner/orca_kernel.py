"""Compiled (numba, cached on disk) kernels of holonomic ORCA and NH-ORCA.

One compiled loop over the robots does what RVO2's Agent::computeNeighbors and
computeNewVelocity do per agent: the neighbour search (a uniform grid instead of RVO2's k-d
tree, same result: the max_neighbors nearest within neighbor_dist, ascending distance), the
obstacle neighbours (RVO2's obstacle-tree walk, so equal distances keep RVO2's order), the
obstacle half-planes, the half-planes of moving obstacles and of the robots, NH-ORCA's kinematic
polygon P_AHV, and the linear programs of planner.linprog. The public, validated entry points
are planner.orca and planner.nhorca; the arrays handed in here must be C-contiguous float64 /
int64 / bool as documented there (numba does not check bounds).

Line buffer rows are [point_x, point_y, direction_x, direction_y] (planner.linprog).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planner.linprog import RVO_EPSILON, lp2, lp3


@njit(cache=True, inline="always")
def _det(ax, ay, bx, by):
    return ax * by - ay * bx


# ---------------------------------------------------------------------------------------------
# Neighbours


@njit(cache=True)
def neighbour_table(pos, neighbor_dist, max_neighbors, idx, d2, cnt):
    """The max_neighbors nearest other robots strictly within neighbor_dist of every robot,
    ascending (squared distance, index): idx (n, m) (n where empty), d2 (n, m) m^2 (inf where
    empty), cnt (n,). A uniform grid of cells ~neighbor_dist/4 wide, scanned ring by ring
    around each robot; the search radius shrinks to the m-th distance once m are found (what
    RVO2's k-d tree query does)."""
    n = pos.shape[0]
    m = max_neighbors
    for i in range(n):
        cnt[i] = 0
        for q in range(m):
            idx[i, q] = n
            d2[i, q] = np.inf
    if n <= 1 or m <= 0 or not neighbor_dist > 0.0:
        return
    xmin = pos[0, 0]
    xmax = pos[0, 0]
    ymin = pos[0, 1]
    ymax = pos[0, 1]
    for i in range(1, n):
        xmin = min(xmin, pos[i, 0])
        xmax = max(xmax, pos[i, 0])
        ymin = min(ymin, pos[i, 1])
        ymax = max(ymax, pos[i, 1])
    h = 0.25 * neighbor_dist
    nx = int((xmax - xmin) / h) + 1
    ny = int((ymax - ymin) / h) + 1
    while nx * ny > 4 * n + 1024:  # sparse, far-flung robots: coarser cells
        h *= 2.0
        nx = int((xmax - xmin) / h) + 1
        ny = int((ymax - ymin) / h) + 1
    reach = int(math.ceil(neighbor_dist / h))
    # robots by cell (counting sort)
    cell = np.empty(n, np.int64)
    start = np.zeros(nx * ny + 1, np.int64)
    for i in range(n):
        cx = min(int((pos[i, 0] - xmin) / h), nx - 1)
        cy = min(int((pos[i, 1] - ymin) / h), ny - 1)
        cell[i] = cy * nx + cx
        start[cell[i] + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    items = np.empty(n, np.int64)
    for i in range(n):
        items[fill[cell[i]]] = i
        fill[cell[i]] += 1
    # cell offsets in order of their smallest possible distance
    side = 2 * reach + 1
    off_x = np.empty(side * side, np.int64)
    off_y = np.empty(side * side, np.int64)
    low = np.empty(side * side)
    margin = 1e-9 * (h + abs(xmin) + abs(xmax) + abs(ymin) + abs(ymax))
    k = 0
    for oy in range(-reach, reach + 1):
        for ox in range(-reach, reach + 1):
            off_x[k] = ox
            off_y[k] = oy
            lx = max((abs(ox) - 1) * h - margin, 0.0)
            ly = max((abs(oy) - 1) * h - margin, 0.0)
            low[k] = lx * lx + ly * ly
            k += 1
    order = np.argsort(low, kind="mergesort")
    for i in range(n):
        px = pos[i, 0]
        py = pos[i, 1]
        cx = cell[i] % nx
        cy = cell[i] // nx
        range_sq = neighbor_dist * neighbor_dist
        c_i = 0
        for o in order:
            if low[o] > range_sq:
                break
            gx = cx + off_x[o]
            gy = cy + off_y[o]
            if gx < 0 or gx >= nx or gy < 0 or gy >= ny:
                continue
            x0 = xmin + gx * h - margin
            x1 = xmin + (gx + 1) * h + margin
            y0 = ymin + gy * h - margin
            y1 = ymin + (gy + 1) * h + margin
            bx = max(x0 - px, 0.0, px - x1)
            by = max(y0 - py, 0.0, py - y1)
            if bx * bx + by * by > range_sq:
                continue
            c = gy * nx + gx
            for s in range(start[c], start[c + 1]):
                j = items[s]
                if j == i:
                    continue
                dx = px - pos[j, 0]
                dy = py - pos[j, 1]
                dd = dx * dx + dy * dy
                if c_i < m:
                    if not dd < range_sq:
                        continue
                    q = c_i
                    c_i += 1
                else:
                    last = d2[i, m - 1]
                    if not (dd < last or (dd == last and j < idx[i, m - 1])):
                        continue
                    q = m - 1
                while q > 0 and (dd < d2[i, q - 1] or (dd == d2[i, q - 1] and j < idx[i, q - 1])):
                    d2[i, q] = d2[i, q - 1]
                    idx[i, q] = idx[i, q - 1]
                    q -= 1
                d2[i, q] = dd
                idx[i, q] = j
                if c_i == m:
                    range_sq = d2[i, m - 1]
        cnt[i] = c_i


# ---------------------------------------------------------------------------------------------
# Half-planes


@njit(cache=True)
def agent_line(px, py, vx, vy, ox, oy, ovx, ovy, comb_r, share, inv_tau, inv_dt, tie):
    """RVO2's ORCA half-plane of a robot at p with velocity v against a disc at o with velocity
    ov, combined radius comb_r; the robot takes ``share`` of the avoidance (0.5 reciprocal,
    1.0 against what does not react). ``tie`` (+1/-1) picks the push direction when the two
    centres coincide (RVO2 divides by zero there). Returns (point_x, point_y, dir_x, dir_y)."""
    rpx = ox - px
    rpy = oy - py
    rvx = vx - ovx
    rvy = vy - ovy
    dist_sq = rpx * rpx + rpy * rpy
    comb_r_sq = comb_r * comb_r
    if dist_sq > comb_r_sq:
        wx = rvx - inv_tau * rpx
        wy = rvy - inv_tau * rpy
        w_len_sq = wx * wx + wy * wy
        dot1 = wx * rpx + wy * rpy
        if dot1 < 0.0 and dot1 * dot1 > comb_r_sq * w_len_sq:
            # project on the cut-off circle
            w_len = math.sqrt(w_len_sq)
            uwx = wx / w_len
            uwy = wy / w_len
            dx = uwy
            dy = -uwx
            s = comb_r * inv_tau - w_len
            ux = s * uwx
            uy = s * uwy
        else:
            # project on the legs
            leg = math.sqrt(dist_sq - comb_r_sq)
            if rpx * wy - rpy * wx > 0.0:
                dx = (rpx * leg - rpy * comb_r) / dist_sq
                dy = (rpx * comb_r + rpy * leg) / dist_sq
            else:
                dx = -(rpx * leg + rpy * comb_r) / dist_sq
                dy = -(-rpx * comb_r + rpy * leg) / dist_sq
            proj = rvx * dx + rvy * dy
            ux = proj * dx - rvx
            uy = proj * dy - rvy
    else:
        # collision: project on the cut-off circle of time dt
        cwx = rvx - inv_dt * rpx
        cwy = rvy - inv_dt * rpy
        cw_len = math.hypot(cwx, cwy)
        if cw_len > 0.0:
            cux = cwx / cw_len
            cuy = cwy / cw_len
        else:
            # the relative velocity sits on the cut-off centre: push away from the other
            rp_len = math.sqrt(dist_sq)
            if rp_len > 0.0:
                cux = -rpx / rp_len
                cuy = -rpy / rp_len
            else:
                cux = tie
                cuy = 0.0
        dx = cuy
        dy = -cux
        s = comb_r * inv_dt - cw_len
        ux = s * cux
        uy = s * cuy
    return vx + share * ux, vy + share * uy, dx, dy


@njit(cache=True)
def _add(lines, c, px, py, dx, dy):
    lines[c, 0] = px
    lines[c, 1] = py
    lines[c, 2] = dx
    lines[c, 3] = dy
    return c + 1


@njit(cache=True)
def obstacle_neighbours(
    px,
    py,
    range_sq,
    point,
    nxt,
    node_vertex,
    node_left,
    node_right,
    out_v,
    out_d2,
    stack_node,
    stack_stage,
):
    """RVO2's KdTree::queryObstacleTreeRecursive and Agent::insertObstacleNeighbor: the edges
    (by first vertex) with the agent strictly on their right and closer than sqrt(range_sq),
    ascending distance, equal distances in the order of the tree walk. Returns the count."""
    cnt = 0
    if node_vertex.shape[0] == 0:
        return 0
    top = 1
    stack_node[0] = 0
    stack_stage[0] = 0
    while top > 0:
        top -= 1
        node = stack_node[top]
        stage = stack_stage[top]
        v1 = node_vertex[node]
        v2 = nxt[v1]
        ax = point[v1, 0]
        ay = point[v1, 1]
        bx = point[v2, 0]
        by = point[v2, 1]
        left_of = (ax - px) * (by - ay) - (ay - py) * (bx - ax)
        if stage == 0:
            stack_node[top] = node
            stack_stage[top] = 1
            top += 1
            near = node_left[node] if left_of >= 0.0 else node_right[node]
            if near >= 0:
                stack_node[top] = near
                stack_stage[top] = 0
                top += 1
            continue
        ex = bx - ax
        ey = by - ay
        e_sq = ex * ex + ey * ey
        if left_of * left_of / e_sq < range_sq:
            if left_of < 0.0:
                r = ((px - ax) * ex + (py - ay) * ey) / e_sq
                if r < 0.0:
                    dd = (px - ax) * (px - ax) + (py - ay) * (py - ay)
                elif r > 1.0:
                    dd = (px - bx) * (px - bx) + (py - by) * (py - by)
                else:
                    qx = px - (ax + r * ex)
                    qy = py - (ay + r * ey)
                    dd = qx * qx + qy * qy
                if dd < range_sq:
                    q = cnt
                    cnt += 1
                    while q > 0 and dd < out_d2[q - 1]:
                        out_d2[q] = out_d2[q - 1]
                        out_v[q] = out_v[q - 1]
                        q -= 1
                    out_d2[q] = dd
                    out_v[q] = v1
            far = node_right[node] if left_of >= 0.0 else node_left[node]
            if far >= 0:
                stack_node[top] = far
                stack_stage[top] = 0
                top += 1
    return cnt


@njit(cache=True)
def _unit(x, y, fx, fy):
    """(x, y) normalised; (fx, fy) where it has no length."""
    n = math.hypot(x, y)
    if n > 0.0:
        return x / n, y / n
    return fx, fy


@njit(cache=True)
def obstacle_lines(
    px,
    py,
    vx,
    vy,
    radius,
    inv_tau_obst,
    range_sq,
    point,
    nxt,
    prv,
    udir,
    convex,
    node_vertex,
    node_left,
    node_right,
    lines,
    nb_v,
    nb_d2,
    stack_node,
    stack_stage,
):
    """RVO2's obstacle half-planes of Agent::computeNewVelocity (already-covered check,
    collisions with vertices and edges, legs from convex and non-convex vertices, foreign legs,
    cut-off circles and line), written to lines[0:count]. Returns count."""
    num = obstacle_neighbours(
        px,
        py,
        range_sq,
        point,
        nxt,
        node_vertex,
        node_left,
        node_right,
        nb_v,
        nb_d2,
        stack_node,
        stack_stage,
    )
    inv = inv_tau_obst
    c = 0
    radius_sq = radius * radius
    for q in range(num):
        o1 = nb_v[q]
        o2 = nxt[o1]
        r1x = point[o1, 0] - px
        r1y = point[o1, 1] - py
        r2x = point[o2, 0] - px
        r2y = point[o2, 1] - py
        covered = False
        for j in range(c):
            lpx = lines[j, 0]
            lpy = lines[j, 1]
            ldx = lines[j, 2]
            ldy = lines[j, 3]
            if (
                _det(inv * r1x - lpx, inv * r1y - lpy, ldx, ldy) - inv * radius >= -RVO_EPSILON
                and _det(inv * r2x - lpx, inv * r2y - lpy, ldx, ldy) - inv * radius >= -RVO_EPSILON
            ):
                covered = True
                break
        if covered:
            continue
        dist_sq1 = r1x * r1x + r1y * r1y
        dist_sq2 = r2x * r2x + r2y * r2y
        ovx = point[o2, 0] - point[o1, 0]
        ovy = point[o2, 1] - point[o1, 1]
        s = (-r1x * ovx - r1y * ovy) / (ovx * ovx + ovy * ovy)
        lx = -r1x - s * ovx
        ly = -r1y - s * ovy
        dist_sq_line = lx * lx + ly * ly
        if s < 0.0 and dist_sq1 <= radius_sq:
            # collision with the left vertex (ignored if non-convex)
            if convex[o1] and dist_sq1 > 0.0:
                dx, dy = _unit(-r1y, r1x, 1.0, 0.0)
                c = _add(lines, c, 0.0, 0.0, dx, dy)
            continue
        if s > 1.0 and dist_sq2 <= radius_sq:
            # collision with the right vertex (ignored if non-convex, or if the next edge
            # takes care of it)
            if convex[o2] and _det(r2x, r2y, udir[o2, 0], udir[o2, 1]) >= 0.0 and dist_sq2 > 0.0:
                dx, dy = _unit(-r2y, r2x, 1.0, 0.0)
                c = _add(lines, c, 0.0, 0.0, dx, dy)
            continue
        if s >= 0.0 and s <= 1.0 and dist_sq_line <= radius_sq:
            # collision with the edge
            c = _add(lines, c, 0.0, 0.0, -udir[o1, 0], -udir[o1, 1])
            continue
        # No collision: the legs (both from one vertex when seen obliquely; a non-convex vertex
        # extends the cut-off line instead).
        if s < 0.0 and dist_sq_line <= radius_sq:
            if not convex[o1]:
                continue
            o2 = o1
            leg1 = math.sqrt(max(dist_sq1 - radius_sq, 0.0))
            llx = (r1x * leg1 - r1y * radius) / dist_sq1
            lly = (r1x * radius + r1y * leg1) / dist_sq1
            rlx = (r1x * leg1 + r1y * radius) / dist_sq1
            rly = (-r1x * radius + r1y * leg1) / dist_sq1
        elif s > 1.0 and dist_sq_line <= radius_sq:
            if not convex[o2]:
                continue
            o1 = o2
            leg2 = math.sqrt(max(dist_sq2 - radius_sq, 0.0))
            llx = (r2x * leg2 - r2y * radius) / dist_sq2
            lly = (r2x * radius + r2y * leg2) / dist_sq2
            rlx = (r2x * leg2 + r2y * radius) / dist_sq2
            rly = (-r2x * radius + r2y * leg2) / dist_sq2
        else:
            if convex[o1]:
                leg1 = math.sqrt(max(dist_sq1 - radius_sq, 0.0))
                llx = (r1x * leg1 - r1y * radius) / dist_sq1
                lly = (r1x * radius + r1y * leg1) / dist_sq1
            else:
                llx = -udir[o1, 0]
                lly = -udir[o1, 1]
            if convex[o2]:
                leg2 = math.sqrt(max(dist_sq2 - radius_sq, 0.0))
                rlx = (r2x * leg2 + r2y * radius) / dist_sq2
                rly = (-r2x * radius + r2y * leg2) / dist_sq2
            else:
                rlx = udir[o1, 0]
                rly = udir[o1, 1]
        # A leg of a convex vertex never points into the neighbouring edge: take that edge's
        # cut-off line instead ("foreign" leg: no line if the velocity projects on it).
        left_nb = prv[o1]
        left_foreign = False
        right_foreign = False
        if convex[o1] and _det(llx, lly, -udir[left_nb, 0], -udir[left_nb, 1]) >= 0.0:
            llx = -udir[left_nb, 0]
            lly = -udir[left_nb, 1]
            left_foreign = True
        if convex[o2] and _det(rlx, rly, udir[o2, 0], udir[o2, 1]) <= 0.0:
            rlx = udir[o2, 0]
            rly = udir[o2, 1]
            right_foreign = True
        lcx = inv * (point[o1, 0] - px)
        lcy = inv * (point[o1, 1] - py)
        rcx = inv * (point[o2, 0] - px)
        rcy = inv * (point[o2, 1] - py)
        cvx = rcx - lcx
        cvy = rcy - lcy
        same = o1 == o2
        if same:
            t = 0.5
        else:
            t = ((vx - lcx) * cvx + (vy - lcy) * cvy) / (cvx * cvx + cvy * cvy)
        t_left = (vx - lcx) * llx + (vy - lcy) * lly
        t_right = (vx - rcx) * rlx + (vy - rcy) * rly
        if (t < 0.0 and t_left < 0.0) or (same and t_left < 0.0 and t_right < 0.0):
            # project on the left cut-off circle
            uwx, uwy = _unit(vx - lcx, vy - lcy, -r1x, -r1y)
            c = _add(lines, c, lcx + radius * inv * uwx, lcy + radius * inv * uwy, uwy, -uwx)
            continue
        if t > 1.0 and t_right < 0.0:
            # project on the right cut-off circle
            uwx, uwy = _unit(vx - rcx, vy - rcy, -r2x, -r2y)
            c = _add(lines, c, rcx + radius * inv * uwx, rcy + radius * inv * uwy, uwy, -uwx)
            continue
        # project on the left leg, the right leg or the cut-off line, whichever is closest
        if t < 0.0 or t > 1.0 or same:
            d_cut = np.inf
        else:
            ex = vx - (lcx + t * cvx)
            ey = vy - (lcy + t * cvy)
            d_cut = ex * ex + ey * ey
        if t_left < 0.0:
            d_left = np.inf
        else:
            ex = vx - (lcx + t_left * llx)
            ey = vy - (lcy + t_left * lly)
            d_left = ex * ex + ey * ey
        if t_right < 0.0:
            d_right = np.inf
        else:
            ex = vx - (rcx + t_right * rlx)
            ey = vy - (rcy + t_right * rly)
            d_right = ex * ex + ey * ey
        if d_cut <= d_left and d_cut <= d_right:
            dx = -udir[o1, 0]
            dy = -udir[o1, 1]
            c = _add(lines, c, lcx + radius * inv * -dy, lcy + radius * inv * dx, dx, dy)
            continue
        if d_left <= d_right:
            if left_foreign:
                continue
            c = _add(lines, c, lcx + radius * inv * -lly, lcy + radius * inv * llx, llx, lly)
            continue
        if right_foreign:
            continue
        dx = -rlx
        dy = -rly
        c = _add(lines, c, rcx + radius * inv * -dy, rcy + radius * inv * dx, dx, dy)
    return c


# ---------------------------------------------------------------------------------------------
# NH-ORCA's kinematic polygon


@njit(cache=True)
def _polygon(eps, heading, grid, t_vert, t_dir, t_len, poly, lines, c):
    """P_AHV of planner.tracking.trackable_polygon for one robot: the table polygon of the
    largest grid value <= eps (scaled by eps / grid[0] below the grid), rotated by the heading,
    into poly (K, 2), and its edges as lines from row c on (edges shorter than 1e-12 m/s
    skipped, as planner.tracking.polygon_lines marks them invalid). Returns the new count."""
    g = grid.shape[0]
    e = max(eps, 0.0)
    lo = 0
    hi = g  # number of grid values <= e, by bisection (searchsorted side="right")
    while lo < hi:
        mid = (lo + hi) // 2
        if grid[mid] <= e:
            lo = mid + 1
        else:
            hi = mid
    k = min(max(lo - 1, 0), g - 1)
    scale = e / grid[0] if e < grid[0] else 1.0
    cs = math.cos(heading)
    sn = math.sin(heading)
    for v in range(t_vert.shape[1]):
        x = t_vert[k, v, 0] * scale
        y = t_vert[k, v, 1] * scale
        px = cs * x - sn * y
        py = sn * x + cs * y
        poly[v, 0] = px
        poly[v, 1] = py
        if t_len[k, v] * scale > 1e-12:
            dx = t_dir[k, v, 0]
            dy = t_dir[k, v, 1]
            c = _add(lines, c, px, py, cs * dx - sn * dy, sn * dx + cs * dy)
    return c


@njit(cache=True)
def _into_polygon(res, poly):
    """Scale res (2,) towards the origin into the convex CCW polygon (a round-off safety net,
    planner.nhorca)."""
    K = poly.shape[0]
    scale = np.inf
    for v in range(K):
        w = v + 1 if v + 1 < K else 0
        ex = poly[w, 0] - poly[v, 0]
        ey = poly[w, 1] - poly[v, 1]
        h = ey * poly[v, 0] - ex * poly[v, 1]
        proj = ey * res[0] - ex * res[1]
        if proj > h + 1e-15 and proj > 0.0:
            scale = min(scale, h / proj)
    scale = min(max(scale, 0.0), 1.0)
    res[0] *= scale
    res[1] *= scale


# ---------------------------------------------------------------------------------------------
# The step


@njit(cache=True)
def tracking_eps(pos, radii, nb_idx, nb_d2, nb_cnt, eps_max, point, nxt, m_pos, m_rad, eps):
    """NH-ORCA's eps_i (m) into eps (n,): min(eps_max, half the gap to every neighbour, half
    the gap to every obstacle edge and moving obstacle), clipped at 0. Half, not all, of the
    gap to an obstacle: a robot facing a wall while it slides along would otherwise use up the
    whole gap in one tick and stop for good at eps = 0; a robot that already overlaps an
    obstacle ignores it here (its half-plane still forbids going deeper), so it can get out."""
    n = pos.shape[0]
    for i in range(n):
        e = eps_max
        for q in range(nb_cnt[i]):
            j = nb_idx[i, q]
            e = min(e, 0.5 * (math.sqrt(nb_d2[i, q]) - radii[i] - radii[j]))
        px = pos[i, 0]
        py = pos[i, 1]
        for v in range(point.shape[0]):
            ax = point[v, 0]
            ay = point[v, 1]
            ex = point[nxt[v], 0] - ax
            ey = point[nxt[v], 1] - ay
            t = ((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey)
            t = min(max(t, 0.0), 1.0)
            gap = math.hypot(px - ax - t * ex, py - ay - t * ey) - radii[i]
            if gap > 0.0:
                e = min(e, 0.5 * gap)
        for k in range(m_pos.shape[0]):
            gap = math.hypot(m_pos[k, 0] - px, m_pos[k, 1] - py) - radii[i] - m_rad[k]
            if gap > 0.0:
                e = min(e, 0.5 * gap)
        eps[i] = max(e, 0.0)


@njit(cache=True)
def step(
    pos,
    vel,
    pref,
    line_radius,
    max_speed,
    static,
    tau,
    dt,
    nb_idx,
    nb_cnt,
    o_point,
    o_next,
    o_prev,
    o_dir,
    o_convex,
    o_node_vertex,
    o_node_left,
    o_node_right,
    tau_obst,
    m_pos,
    m_vel,
    m_rad,
    moving_dist,
    use_polygon,
    heading,
    eps,
    poly_grid,
    poly_vert,
    poly_dir,
    poly_len,
    result,
    fallback,
):
    """New velocities of every robot (RVO2's computeNewVelocity; with ``use_polygon`` NH-ORCA's,
    intersected with P_AHV).

    pos, vel, pref (n, 2); line_radius (n,) m: the radius in the half-planes (r, or r + eps for
    NH-ORCA); max_speed (n,) m/s; static (n,) bool: robots that do not react (result 0; the
    others take the whole avoidance against them, and vel must hold 0 for them); nb_idx (n, m),
    nb_cnt (n,): the neighbour table; o_*: an ObstacleSet's arrays, tau_obst its time horizon;
    m_pos, m_vel (k, 2), m_rad (k,): moving obstacles, those closer than moving_dist count;
    heading, eps (n,), poly_grid (G,), poly_vert, poly_dir (G, K, 2), poly_len (G, K): P_AHV
    (planner.tracking.PolygonTable; use_polygon only).
    Writes result (n, 2) and fallback (n,) (True where the 3-D program ran).
    Lines per robot: obstacle lines, P_AHV edges (hard), moving obstacles, robots (soft).
    """
    n = pos.shape[0]
    m = nb_idx.shape[1]
    n_vert = o_point.shape[0]
    n_mov = m_pos.shape[0]
    K = poly_vert.shape[1] if use_polygon else 0
    cap = n_vert + K + n_mov + m + 1
    lines = np.empty((cap, 4))
    proj = np.empty((cap, 4))
    nb_v = np.empty(n_vert + 1, np.int64)
    nb_d2 = np.empty(n_vert + 1)
    stack_node = np.empty(2 * o_node_vertex.shape[0] + 2, np.int64)
    stack_stage = np.empty(2 * o_node_vertex.shape[0] + 2, np.int64)
    poly = np.empty((max(K, 1), 2))
    res = np.empty(2)
    inv_tau = 1.0 / tau
    inv_dt = 1.0 / dt
    inv_tau_obst = 1.0 / tau_obst
    moving_sq = moving_dist * moving_dist
    for i in range(n):
        fallback[i] = False
        if static[i]:
            result[i, 0] = 0.0
            result[i, 1] = 0.0
            continue
        px = pos[i, 0]
        py = pos[i, 1]
        vx = vel[i, 0]
        vy = vel[i, 1]
        r = line_radius[i]
        c = 0
        if n_vert > 0:
            reach = tau_obst * max_speed[i] + r
            c = obstacle_lines(
                px, py, vx, vy, r, inv_tau_obst, reach * reach,
                o_point, o_next, o_prev, o_dir, o_convex,
                o_node_vertex, o_node_left, o_node_right,
                lines, nb_v, nb_d2, stack_node, stack_stage,
            )  # fmt: skip
        if use_polygon:
            c_before = c
            c = _polygon(
                eps[i], heading[i], poly_grid, poly_vert, poly_dir, poly_len, poly, lines, c
            )
            if c == c_before:  # eps = 0: P_AHV is the point 0, stand still
                result[i, 0] = 0.0
                result[i, 1] = 0.0
                continue
        num_hard = c
        for k in range(n_mov):
            dx = m_pos[k, 0] - px
            dy = m_pos[k, 1] - py
            if dx * dx + dy * dy < moving_sq:
                lx, ly, ldx, ldy = agent_line(
                    px, py, vx, vy, m_pos[k, 0], m_pos[k, 1], m_vel[k, 0], m_vel[k, 1],
                    r + m_rad[k], 1.0, inv_tau, inv_dt, 1.0,
                )  # fmt: skip
                c = _add(lines, c, lx, ly, ldx, ldy)
        for q in range(nb_cnt[i]):
            j = nb_idx[i, q]
            share = 1.0 if static[j] else 0.5
            lx, ly, ldx, ldy = agent_line(
                px, py, vx, vy, pos[j, 0], pos[j, 1], vel[j, 0], vel[j, 1],
                r + line_radius[j], share, inv_tau, inv_dt, 1.0 if i < j else -1.0,
            )  # fmt: skip
            c = _add(lines, c, lx, ly, ldx, ldy)
        f = lp2(lines, c, max_speed[i], pref[i, 0], pref[i, 1], False, res)
        if f < c:
            lp3(lines, c, num_hard, f, max_speed[i], res, proj)
            fallback[i] = True
        if use_polygon:
            _into_polygon(res, poly)
        result[i, 0] = res[0]
        result[i, 1] = res[1]


@njit(cache=True)
def agent_lines_table(pos, vel, line_radius, static, nb_idx, nb_cnt, tau, dt, point, direction):
    """The robot half-planes only, one slot per neighbour: point, direction (n, m, 2); empty
    slots get point 0 and direction (1, 0). vel must hold 0 for static robots."""
    n, m = nb_idx.shape
    inv_tau = 1.0 / tau
    inv_dt = 1.0 / dt
    for i in range(n):
        for q in range(m):
            if q < nb_cnt[i]:
                j = nb_idx[i, q]
                share = 1.0 if static[j] else 0.5
                lx, ly, ldx, ldy = agent_line(
                    pos[i, 0], pos[i, 1], vel[i, 0], vel[i, 1], pos[j, 0], pos[j, 1],
                    vel[j, 0], vel[j, 1], line_radius[i] + line_radius[j], share, inv_tau,
                    inv_dt, 1.0 if i < j else -1.0,
                )  # fmt: skip
                point[i, q, 0] = lx
                point[i, q, 1] = ly
                direction[i, q, 0] = ldx
                direction[i, q, 1] = ldy
            else:
                point[i, q, 0] = 0.0
                point[i, q, 1] = 0.0
                direction[i, q, 0] = 1.0
                direction[i, q, 1] = 0.0


# ---------------------------------------------------------------------------------------------
# Unicycle controls and the whole calls


@njit(cache=True)
def unicycle_controls(vh, heading, t_o, w_lim, v_lim, wheel_base, v, w):
    """planner.tracking.controls: v (n,) m/s, w (n,) rad/s tracking vh (n, 2) from heading."""
    two_pi = 2.0 * math.pi
    for i in range(vh.shape[0]):
        speed = math.hypot(vh[i, 0], vh[i, 1])
        theta = 0.0
        if speed > 1e-12:
            theta = (math.atan2(vh[i, 1], vh[i, 0]) - heading[i] + math.pi) % two_pi - math.pi
            if theta == -math.pi:
                theta = math.pi
        sign = 1.0 if theta > 0.0 else (-1.0 if theta < 0.0 else 0.0)
        wi = sign * min(abs(theta) / t_o, w_lim)
        v_cap = max(v_lim - abs(wi) * 0.5 * wheel_base, 0.0)
        h = 0.5 * abs(theta)
        if h < 1e-6:
            ratio = 1.0 - h * h / 3.0
        else:
            t = math.tan(h)
            ratio = h / (1.0 if t == 0.0 else t)
        ratio = max(ratio, 0.0)
        v[i] = min(max(speed * ratio, 0.0), v_cap)
        w[i] = wi


@njit(cache=True)
def orca_all(
    pos,
    vel,
    pref,
    radius,
    max_speed,
    static,
    tau,
    dt,
    neighbor_dist,
    max_neighbors,
    o_point,
    o_next,
    o_prev,
    o_dir,
    o_convex,
    o_node_vertex,
    o_node_left,
    o_node_right,
    tau_obst,
    m_pos,
    m_vel,
    m_rad,
    result,
    fallback,
):
    """Holonomic ORCA for every robot: neighbours, then step() (arguments as there)."""
    n = pos.shape[0]
    m = max(max_neighbors, 0)
    idx = np.empty((n, m), np.int64)
    d2 = np.empty((n, m))
    cnt = np.empty(n, np.int64)
    neighbour_table(pos, neighbor_dist, m, idx, d2, cnt)
    none = np.zeros(n)
    step(
        pos, vel, pref, radius, max_speed, static, tau, dt, idx, cnt,
        o_point, o_next, o_prev, o_dir, o_convex, o_node_vertex, o_node_left, o_node_right,
        tau_obst, m_pos, m_vel, m_rad, neighbor_dist,
        False, none, none, np.ones(1), np.zeros((1, 1, 2)), np.zeros((1, 1, 2)), np.zeros((1, 1)),
        result, fallback,
    )  # fmt: skip


@njit(cache=True)
def nh_all(
    pos,
    heading,
    vel,
    pref,
    radius,
    eps_max,
    margin_eps,
    v_lim,
    static,
    tau,
    dt,
    neighbor_dist,
    max_neighbors,
    o_point,
    o_next,
    o_prev,
    o_dir,
    o_convex,
    o_node_vertex,
    o_node_left,
    o_node_right,
    tau_obst,
    m_pos,
    m_vel,
    m_rad,
    poly_grid,
    poly_vert,
    poly_dir,
    poly_len,
    t_o,
    w_lim,
    wheel_base,
    result,
    v,
    w,
    eps,
    fallback,
):
    """NH-ORCA for every robot: neighbours, eps (tracking_eps), step() with P_AHV (radii
    radius + eps_max, or radius + eps_i with margin_eps), then the unicycle controls."""
    n = pos.shape[0]
    m = max(max_neighbors, 0)
    idx = np.empty((n, m), np.int64)
    d2 = np.empty((n, m))
    cnt = np.empty(n, np.int64)
    neighbour_table(pos, neighbor_dist, m, idx, d2, cnt)
    radii = np.full(n, radius)
    tracking_eps(pos, radii, idx, d2, cnt, eps_max, o_point, o_next, m_pos, m_rad, eps)
    line_radius = np.empty(n)
    for i in range(n):
        line_radius[i] = radius + (eps[i] if margin_eps else eps_max)
    step(
        pos, vel, pref, line_radius, np.full(n, v_lim), static, tau, dt, idx, cnt,
        o_point, o_next, o_prev, o_dir, o_convex, o_node_vertex, o_node_left, o_node_right,
        tau_obst, m_pos, m_vel, m_rad, neighbor_dist,
        True, heading, eps, poly_grid, poly_vert, poly_dir, poly_len,
        result, fallback,
    )  # fmt: skip
    unicycle_controls(result, heading, t_o, w_lim, v_lim, wheel_base, v, w)
    for i in range(n):
        if static[i]:
            v[i] = 0.0
            w[i] = 0.0

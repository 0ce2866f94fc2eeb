"""A slow, per-robot, line-by-line transcription of RVO2's Agent.cc (agents only) in float64.

The vectorised planner.linprog / planner.orca are checked against this (same algorithm,
same precision: must agree to round-off) and against pyrvo (the C++ RVO2, float32).
"""

from __future__ import annotations

import math

EPS = 1e-5


def det(a, b):
    return a[0] * b[1] - a[1] * b[0]


def dot(a, b):
    return a[0] * b[0] + a[1] * b[1]


def sub(a, b):
    return (a[0] - b[0], a[1] - b[1])


def add(a, b):
    return (a[0] + b[0], a[1] + b[1])


def mul(s, a):
    return (s * a[0], s * a[1])


def normalize(a):
    n = math.hypot(a[0], a[1])
    return (a[0] / n, a[1] / n)


def lp1(lines, line_no, radius, opt, direction_opt, result):
    p, d = lines[line_no]
    dp = dot(p, d)
    disc = dp * dp + radius * radius - dot(p, p)
    if disc < 0.0:
        return False, result
    s = math.sqrt(disc)
    t_left, t_right = -dp - s, -dp + s
    for i in range(line_no):
        pi, di = lines[i]
        denom = det(d, di)
        numer = det(di, sub(p, pi))
        if abs(denom) <= EPS:
            if numer < 0.0:
                return False, result
            continue
        t = numer / denom
        if denom >= 0.0:
            t_right = min(t_right, t)
        else:
            t_left = max(t_left, t)
        if t_left > t_right:
            return False, result
    if direction_opt:
        t = t_right if dot(opt, d) > 0.0 else t_left
    else:
        t = dot(d, sub(opt, p))
        t = t_left if t < t_left else (t_right if t > t_right else t)
    return True, add(p, mul(t, d))


def lp2(lines, radius, opt, direction_opt):
    if direction_opt:
        result = mul(radius, opt)
    elif dot(opt, opt) > radius * radius:
        result = mul(radius, normalize(opt))
    else:
        result = opt
    for i in range(len(lines)):
        p, d = lines[i]
        if det(d, sub(p, result)) > 0.0:
            ok, new = lp1(lines, i, radius, opt, direction_opt, result)
            if not ok:
                return i, result
            result = new
    return len(lines), result


def lp3(lines, num_obst, begin, radius, result):
    distance = 0.0
    for i in range(begin, len(lines)):
        pi, di = lines[i]
        if det(di, sub(pi, result)) > distance:
            proj = list(lines[:num_obst])
            for j in range(num_obst, i):
                pj, dj = lines[j]
                determinant = det(di, dj)
                if abs(determinant) <= EPS:
                    if dot(di, dj) > 0.0:
                        continue
                    point = mul(0.5, add(pi, pj))
                else:
                    point = add(pi, mul(det(dj, sub(pi, pj)) / determinant, di))
                proj.append((point, normalize(sub(dj, di))))
            fail, new = lp2(proj, radius, (-di[1], di[0]), True)
            if fail >= len(proj):
                result = new
            distance = det(di, sub(pi, result))
    return result


def solve(lines, num_obst, radius, pref):
    fail, result = lp2(lines, radius, pref, False)
    if fail < len(lines):
        result = lp3(lines, num_obst, fail, radius, result)
    return result


def agent_lines(pos, vel, radius, nbrs, tau, dt, static=()):
    """ORCA lines of one agent; nbrs: list of (position, velocity, radius, is_static)."""
    lines = []
    for other_p, other_v, other_r, other_static in nbrs:
        rp = sub(other_p, pos)
        rv = sub(vel, other_v)
        dist_sq = dot(rp, rp)
        cr = radius + other_r
        cr_sq = cr * cr
        if dist_sq > cr_sq:
            w = sub(rv, mul(1.0 / tau, rp))
            w_len_sq = dot(w, w)
            dp = dot(w, rp)
            if dp < 0.0 and dp * dp > cr_sq * w_len_sq:
                w_len = math.sqrt(w_len_sq)
                uw = mul(1.0 / w_len, w)
                direction = (uw[1], -uw[0])
                u = mul(cr / tau - w_len, uw)
            else:
                leg = math.sqrt(dist_sq - cr_sq)
                if det(rp, w) > 0.0:
                    direction = (
                        (rp[0] * leg - rp[1] * cr) / dist_sq,
                        (rp[0] * cr + rp[1] * leg) / dist_sq,
                    )
                else:
                    direction = (
                        -(rp[0] * leg + rp[1] * cr) / dist_sq,
                        -(-rp[0] * cr + rp[1] * leg) / dist_sq,
                    )
                u = sub(mul(dot(rv, direction), direction), rv)
        else:
            w = sub(rv, mul(1.0 / dt, rp))
            w_len = math.hypot(w[0], w[1])
            uw = mul(1.0 / w_len, w)
            direction = (uw[1], -uw[0])
            u = mul(cr / dt - w_len, uw)
        share = 1.0 if other_static else 0.5
        lines.append((add(vel, mul(share, u)), direction))
    return lines


def neighbours(positions, i, neighbor_dist, max_neighbors):
    """Indices of the max_neighbors nearest others strictly within neighbor_dist, ascending."""
    p = positions[i]
    cand = []
    for j in range(len(positions)):
        if j == i:
            continue
        d2 = (positions[j][0] - p[0]) ** 2 + (positions[j][1] - p[1]) ** 2
        if d2 < neighbor_dist * neighbor_dist:
            cand.append((d2, j))
    cand.sort()
    return [j for _, j in cand[:max_neighbors]]


def orca_step(
    positions,
    velocities,
    preferred,
    radii,
    max_speed,
    tau,
    dt,
    neighbor_dist,
    max_neighbors,
    static=None,
):
    """New velocities of all agents, one at a time (RVO2's computeNewVelocity loop)."""
    n = len(positions)
    static = [False] * n if static is None else [bool(s) for s in static]
    vel = [(0.0, 0.0) if static[k] else tuple(map(float, velocities[k])) for k in range(n)]
    out = []
    for i in range(n):
        if static[i]:
            out.append((0.0, 0.0))
            continue
        nb = neighbours(positions, i, neighbor_dist, max_neighbors)
        lines = agent_lines(
            tuple(map(float, positions[i])),
            vel[i],
            float(radii[i]),
            [(tuple(map(float, positions[j])), vel[j], float(radii[j]), static[j]) for j in nb],
            tau,
            dt,
        )
        out.append(solve(lines, 0, max_speed, tuple(map(float, preferred[i]))))
    return out


# ---------------------------------------------------------------------------------------------
# Obstacles: RVO2's KdTree::queryObstacleTreeRecursive, Agent::insertObstacleNeighbor and the
# obstacle half-planes of Agent::computeNewVelocity, on a planner.obstacles.ObstacleSet (its
# vertex ring after RVO2's splits and its tree), one agent at a time.


def left_of(a, b, c):
    return det(sub(a, c), sub(b, a))


def obstacle_neighbours(obs, pos, range_sq):
    """Edge ids (first vertex) in RVO2's obstacleNeighbors_ order."""
    found = []  # (distSq, vertex), insertion-sorted as RVO2 does

    def insert(v1):
        a = tuple(obs.point[v1])
        b = tuple(obs.point[obs.next[v1]])
        ab = sub(b, a)
        r = dot(sub(pos, a), ab) / dot(ab, ab)
        if r < 0.0:
            d2 = dot(sub(pos, a), sub(pos, a))
        elif r > 1.0:
            d2 = dot(sub(pos, b), sub(pos, b))
        else:
            q = sub(pos, add(a, mul(r, ab)))
            d2 = dot(q, q)
        if d2 < range_sq:
            found.append((d2, v1))
            i = len(found) - 1
            while i != 0 and d2 < found[i - 1][0]:
                found[i] = found[i - 1]
                i -= 1
            found[i] = (d2, v1)

    def query(node):
        if node < 0:
            return
        v1 = int(obs.node_vertex[node])
        a = tuple(obs.point[v1])
        b = tuple(obs.point[obs.next[v1]])
        agent_left = left_of(a, b, pos)
        query(int(obs.node_left[node] if agent_left >= 0.0 else obs.node_right[node]))
        if agent_left * agent_left / dot(sub(b, a), sub(b, a)) < range_sq:
            if agent_left < 0.0:
                insert(v1)
            query(int(obs.node_right[node] if agent_left >= 0.0 else obs.node_left[node]))

    if obs.node_vertex.shape[0]:
        query(0)
    return [v for _, v in found]


def legs_from(rel, dist_sq, radius):
    """Left and right leg directions of the disc of `radius` around a vertex at rel."""
    leg = math.sqrt(dist_sq - radius * radius)
    left = ((rel[0] * leg - rel[1] * radius) / dist_sq, (rel[0] * radius + rel[1] * leg) / dist_sq)
    right = (
        (rel[0] * leg + rel[1] * radius) / dist_sq,
        (-rel[0] * radius + rel[1] * leg) / dist_sq,
    )
    return left, right


def dist_to(vel, c, d, tt):
    q = sub(vel, add(c, mul(tt, d)))
    return dot(q, q)


def obstacle_lines(obs, pos, vel, radius, tau_obst, max_speed):
    """The obstacle ORCA lines of one agent (RVO2's first numObstLines lines)."""
    inv = 1.0 / tau_obst
    lines = []
    P = [tuple(p) for p in obs.point]
    D = [tuple(d) for d in obs.direction]
    nxt, prv, convex = obs.next, obs.prev, obs.convex
    reach = tau_obst * max_speed + radius
    for o1 in obstacle_neighbours(obs, pos, reach * reach):
        o2 = int(nxt[o1])
        rel1 = sub(P[o1], pos)
        rel2 = sub(P[o2], pos)
        covered = False
        for lp, ld in lines:
            if (
                det(sub(mul(inv, rel1), lp), ld) - inv * radius >= -EPS
                and det(sub(mul(inv, rel2), lp), ld) - inv * radius >= -EPS
            ):
                covered = True
                break
        if covered:
            continue
        dist_sq1 = dot(rel1, rel1)
        dist_sq2 = dot(rel2, rel2)
        radius_sq = radius * radius
        ov = sub(P[o2], P[o1])
        s = dot(mul(-1.0, rel1), ov) / dot(ov, ov)
        dl = sub(mul(-1.0, rel1), mul(s, ov))
        dist_sq_line = dot(dl, dl)
        if s < 0.0 and dist_sq1 <= radius_sq:
            if convex[o1]:
                lines.append(((0.0, 0.0), normalize((-rel1[1], rel1[0]))))
            continue
        if s > 1.0 and dist_sq2 <= radius_sq:
            if convex[o2] and det(rel2, D[o2]) >= 0.0:
                lines.append(((0.0, 0.0), normalize((-rel2[1], rel2[0]))))
            continue
        if 0.0 <= s <= 1.0 and dist_sq_line <= radius_sq:
            lines.append(((0.0, 0.0), mul(-1.0, D[o1])))
            continue

        if s < 0.0 and dist_sq_line <= radius_sq:
            if not convex[o1]:
                continue
            o2 = o1
            left_leg, right_leg = legs_from(rel1, dist_sq1, radius)
        elif s > 1.0 and dist_sq_line <= radius_sq:
            if not convex[o2]:
                continue
            o1 = o2
            left_leg, right_leg = legs_from(rel2, dist_sq2, radius)
        else:
            left_leg = legs_from(rel1, dist_sq1, radius)[0] if convex[o1] else mul(-1.0, D[o1])
            right_leg = legs_from(rel2, dist_sq2, radius)[1] if convex[o2] else D[o1]
        left_nb = int(prv[o1])
        left_foreign = right_foreign = False
        if convex[o1] and det(left_leg, mul(-1.0, D[left_nb])) >= 0.0:
            left_leg = mul(-1.0, D[left_nb])
            left_foreign = True
        if convex[o2] and det(right_leg, D[o2]) <= 0.0:
            right_leg = D[o2]
            right_foreign = True
        left_cut = mul(inv, sub(P[o1], pos))
        right_cut = mul(inv, sub(P[o2], pos))
        cut_vec = sub(right_cut, left_cut)
        t = 0.5 if o1 == o2 else dot(sub(vel, left_cut), cut_vec) / dot(cut_vec, cut_vec)
        t_left = dot(sub(vel, left_cut), left_leg)
        t_right = dot(sub(vel, right_cut), right_leg)
        if (t < 0.0 and t_left < 0.0) or (o1 == o2 and t_left < 0.0 and t_right < 0.0):
            uw = normalize(sub(vel, left_cut))
            lines.append((add(left_cut, mul(radius * inv, uw)), (uw[1], -uw[0])))
            continue
        if t > 1.0 and t_right < 0.0:
            uw = normalize(sub(vel, right_cut))
            lines.append((add(right_cut, mul(radius * inv, uw)), (uw[1], -uw[0])))
            continue

        inf = float("inf")
        d_cut = inf if (t < 0.0 or t > 1.0 or o1 == o2) else dist_to(vel, left_cut, cut_vec, t)
        d_left = inf if t_left < 0.0 else dist_to(vel, left_cut, left_leg, t_left)
        d_right = inf if t_right < 0.0 else dist_to(vel, right_cut, right_leg, t_right)
        if d_cut <= d_left and d_cut <= d_right:
            d = mul(-1.0, D[o1])
            lines.append((add(left_cut, mul(radius * inv, (-d[1], d[0]))), d))
            continue
        if d_left <= d_right:
            if left_foreign:
                continue
            d = left_leg
            lines.append((add(left_cut, mul(radius * inv, (-d[1], d[0]))), d))
            continue
        if right_foreign:
            continue
        d = mul(-1.0, right_leg)
        lines.append((add(right_cut, mul(radius * inv, (-d[1], d[0]))), d))
    return lines


def moving_lines(pos, vel, radius, moving, neighbor_dist, tau, dt):
    """Lines against non-reacting discs (positions, velocities, radii) closer than
    neighbor_dist, in their order: agent lines with the whole avoidance."""
    m_pos, m_vel, m_rad = moving
    near = [
        (tuple(map(float, m_pos[k])), tuple(map(float, m_vel[k])), float(m_rad[k]), True)
        for k in range(len(m_pos))
        if dot(sub(tuple(m_pos[k]), pos), sub(tuple(m_pos[k]), pos)) < neighbor_dist**2
    ]
    return agent_lines(pos, vel, radius, near, tau, dt)


def orca_step_obstacles(
    positions,
    velocities,
    preferred,
    radii,
    max_speed,
    tau,
    dt,
    neighbor_dist,
    max_neighbors,
    obs,
    tau_obst,
    moving=None,
):
    """orca_step with RVO2's obstacles (an ObstacleSet) and moving obstacles."""
    n = len(positions)
    out = []
    for i in range(n):
        p = tuple(map(float, positions[i]))
        v = tuple(map(float, velocities[i]))
        r = float(radii[i])
        hard = obstacle_lines(obs, p, v, r, tau_obst, max_speed)
        soft = []
        if moving is not None:
            soft += moving_lines(p, v, r, moving, neighbor_dist, tau, dt)
        nb = neighbours(positions, i, neighbor_dist, max_neighbors)
        soft += agent_lines(
            p,
            v,
            r,
            [
                (
                    tuple(map(float, positions[j])),
                    tuple(map(float, velocities[j])),
                    float(radii[j]),
                    False,
                )
                for j in nb
            ],
            tau,
            dt,
        )
        out.append(solve(hard + soft, len(hard), max_speed, tuple(map(float, preferred[i]))))
    return out

"""The exact assignment's sparse machinery (used by :class:`planner.assign.WarmAssignment`).

The problem: robots i at p_i, goals j at g_j, cost c_ij = |p_i - g_j|^2 (m^2), a bijection of
least total cost. The solver keeps one price v_j per goal; robot i may hold goal j only while
j minimises c_ij - v_j over its candidate goals (dual feasibility and complementary slackness
on the candidate graph). An assignment whose robots each hold a goal minimising c_ij - v_j over
*all* goals is optimal (linear-programming duality). Three parts:

- **Sparse shortest augmenting paths** (:func:`augment_all`): Jonker-Volgenant's augmentation
  (Dijkstra on reduced costs from a free robot to the nearest free goal, then the prices of the
  goals scanned update and the path flips), over each robot's candidate goals only (a list per
  robot, ``adj[i, :deg[i]]``) with a binary heap: O(K log) per robot scanned instead of O(n).
  The candidate graph always holds a perfect matching (the identity on a cold solve, the
  previous assignment on a warm one), so every free robot has an augmenting path.
- **The certificate over all n^2 pairs in O(n log n)** (:class:`PowerIndex`): robot i's best
  goal minimises c_ij - v_j = |p_i - g_j|^2 - v_j, a power distance. The prices' smooth part
  is taken out exactly by a fitted quadric, and a quadtree over the goals whose nodes bound the
  rest of the prices by a plane finds every robot's best goal exactly (climbing from its own
  cell, pruning nodes that cannot beat the best so far). The reduced costs of the goals it
  returns are recomputed directly, so round-off only enters through the choice among goals
  within ~1e-16 of each other relative to the terms' magnitude, far below the certificate's
  tolerance (:func:`certificate_scale`). :class:`DenseIndex` answers the same queries by a
  scan of every goal (small n).
- **Pricing rounds** (in WarmAssignment): a robot that the certificate finds preferring a goal
  outside its candidates gets its few best goals at the current prices as new candidates and is
  freed; the free robots are re-inserted by sparse augmenting paths; repeat until the
  certificate holds over all pairs (column generation: the candidate graph only grows, so it
  ends; in practice within a few rounds).

A cold solve of up to a thousand robots starts from the prices of the Gaussian optimal-transport
map between the two point clouds (:func:`affine_prices`; larger ones from a coarser problem's,
planner.assign._cold_solve, grouping along :func:`hilbert_order`): matching the means and
covariances, g ~ A p + t with A symmetric positive definite; with
v_j = |g_j|^2 - (g_j - t)^T A^-1 (g_j - t) robot i's best goal is the goal nearest A p_i + t (in
the A^-1 metric), so the first candidates (each robot's K best goals at these prices) already
hold most of the optimal assignment even when the crowd has to travel far.
"""

from __future__ import annotations

import numba
import numpy as np


def affine_prices(p: np.ndarray, g: np.ndarray) -> np.ndarray:
    """(n,) float64 starting prices, m^2, from the Gaussian optimal-transport map p -> g.

    p, g: (n, 2) robot and goal positions (centred by the caller), m. A is the symmetric
    positive definite map between the covariances (Sigma_p^-1/2 (Sigma_p^1/2 Sigma_g
    Sigma_p^1/2)^1/2 Sigma_p^-1/2), t = mean(g) - A mean(p); both covariances are regularised so
    that a point cloud on a line or a point gives a finite map. Any prices are a valid start."""
    mp, mg = p.mean(axis=0), g.mean(axis=0)
    cp = np.cov((p - mp).T, bias=True).reshape(2, 2)
    cg = np.cov((g - mg).T, bias=True).reshape(2, 2)
    reg = 1e-9 * (np.trace(cp) + np.trace(cg)) + 1e-18
    cp = cp + reg * np.eye(2)
    cg = cg + reg * np.eye(2)
    root = _sqrtm(cp)
    inv_root = np.linalg.inv(root)
    a = inv_root @ _sqrtm(root @ cg @ root) @ inv_root
    a = 0.5 * (a + a.T)
    t = mg - a @ mp
    d = g - t
    a_inv = np.linalg.inv(a)
    quad = np.einsum("ij,jk,ik->i", d, a_inv, d)
    return np.einsum("ij,ij->i", g, g) - quad


def hilbert_order(x: np.ndarray, y: np.ndarray, bits: int = 16) -> np.ndarray:
    """(n,) int64: the points (x, y) (n,) sorted along a Hilbert curve over their bounding box
    (quantised to 2^bits cells a side; ties by index). Consecutive points are close."""
    side = 1 << bits
    x0, y0 = float(x.min()), float(y.min())
    span = max(float(x.max()) - x0, float(y.max()) - y0, 1e-300)
    xi = np.minimum(((x - x0) / span * side).astype(np.int64), side - 1)
    yi = np.minimum(((y - y0) / span * side).astype(np.int64), side - 1)
    d = np.zeros(x.shape[0], np.int64)
    s = side >> 1
    while s > 0:
        rx = (xi & s) > 0
        ry = (yi & s) > 0
        d += s * s * ((3 * rx.astype(np.int64)) ^ ry.astype(np.int64))
        # rotate the quadrant
        flip = ~ry & rx
        xi = np.where(flip, side - 1 - xi, xi)
        yi = np.where(flip, side - 1 - yi, yi)
        swap = ~ry
        xi, yi = np.where(swap, yi, xi), np.where(swap, xi, yi)
        s >>= 1
    return np.argsort(d, kind="stable")


def _sqrtm(m: np.ndarray) -> np.ndarray:
    """Square root of a symmetric positive semi-definite 2 x 2 matrix."""
    w, q = np.linalg.eigh(m)
    return (q * np.sqrt(np.maximum(w, 0.0))) @ q.T


class PowerIndex:
    """Each robot's goals of least c_ij - v_j at fixed prices, exactly (ties in any order).

    ``PowerIndex(px, py, gx, gy, v)``: robot coordinates px, py (n,) (the queries' extent),
    goal coordinates gx, gy (m,), m; prices v (m,), m^2. ``query(rows, k, own)``: (len(rows), k)
    int64, robot rows[r]'s k best goals, best first; with k = 1 and own (len(rows),) the
    robots' goals, own[r] is returned unless another goal is strictly better (the
    certificate's query: the bound it gives prunes from the start).

    The prices' smooth part is taken out first, exactly: v_j = g_j^T (I - M) g_j + 2 a . g_j +
    r_j with M positive definite and a from a least-squares quadric fit, r_j the rest. Then
    c_ij - v_j = |L g_j - L^-1 (p_i + a)|^2 - r_j + (terms of robot i alone), L = M^1/2: a
    power distance between the moved robots and the goals whose weights r span little (a crowd
    that travels far has prices spanning m^2, mostly the linear part a, which moves the robots
    onto their goals). :func:`_grid_build` / :func:`_grid_query` search it on a quadtree."""

    def __init__(
        self, px: np.ndarray, py: np.ndarray, gx: np.ndarray, gy: np.ndarray, v: np.ndarray
    ) -> None:
        coef = _quadric_fit(gx, gy, v)
        q = np.array([[coef[0], 0.5 * coef[1]], [0.5 * coef[1], coef[2]]])
        w, e = np.linalg.eigh(np.eye(2) - q)
        w = np.clip(w, 0.05, 20.0)  # M positive definite and not too skewed; r takes the rest
        m = (e * w) @ e.T
        root = (e * np.sqrt(w)) @ e.T
        self._inv_root = (e / np.sqrt(w)) @ e.T
        self._a = 0.5 * coef[3:5]
        a = self._a
        # r = v - (|g|^2 - g^T M g) - 2 a . g
        self._r = np.ascontiguousarray(
            v
            - ((1.0 - m[0, 0]) * gx * gx - 2.0 * m[0, 1] * gx * gy + (1.0 - m[1, 1]) * gy * gy)
            - 2.0 * (a[0] * gx + a[1] * gy)
        )
        self._hx = np.ascontiguousarray(root[0, 0] * gx + root[0, 1] * gy)
        self._hy = np.ascontiguousarray(root[1, 0] * gx + root[1, 1] * gy)
        self._qx, self._qy = self._moved(px, py)
        self._grid = _grid_build(self._qx, self._qy, self._hx, self._hy, self._r)
        self._hs = self._cell_ordered(self._r)

    def _cell_ordered(self, r: np.ndarray) -> np.ndarray:
        """(m, 3) [hx, hy, r] of the goals in the quadtree's cell order (the cell scans read
        them consecutively)."""
        items = self._grid[7]
        return np.ascontiguousarray(np.column_stack([self._hx[items], self._hy[items], r[items]]))

    def lowered(self, v: np.ndarray, before: np.ndarray) -> PowerIndex | None:
        """The index at prices v that are nowhere above the prices ``before`` it was built for
        (the augmenting paths only lower prices), without rebuilding: the weights r fall by as
        much as the prices, so every node's bound on r stays an upper bound (looser only);
        None when some price rose."""
        if np.any(v > before):
            return None
        out = object.__new__(PowerIndex)
        out.__dict__.update(self.__dict__)
        out._r = np.ascontiguousarray(self._r + (v - before))
        out._hs = self._cell_ordered(out._r)
        return out

    def _moved(self, px: np.ndarray, py: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        sx, sy = px + self._a[0], py + self._a[1]
        b = self._inv_root
        return (
            np.ascontiguousarray(b[0, 0] * sx + b[0, 1] * sy),
            np.ascontiguousarray(b[1, 0] * sx + b[1, 1] * sy),
        )

    def query(self, rows: np.ndarray, k: int, own: np.ndarray | None = None) -> np.ndarray:
        rows = np.asarray(rows, np.int64)
        return _grid_query(
            *self._grid,
            self._qx[rows],
            self._qy[rows],
            self._hx,
            self._hy,
            self._r,
            self._hs,
            k,
            np.zeros(0, np.int64) if own is None else np.ascontiguousarray(own, np.int64),
        )


class DenseIndex:
    """:class:`PowerIndex`'s queries by a scan over every goal, O(m) per query: cheaper than
    building the quadtree for a few thousand pairs' worth of robots (small n)."""

    def __init__(
        self, px: np.ndarray, py: np.ndarray, gx: np.ndarray, gy: np.ndarray, v: np.ndarray
    ) -> None:
        self._args = (px, py, gx, gy, v)

    def lowered(self, v: np.ndarray, before: np.ndarray) -> DenseIndex:
        """The index at the prices v (nothing to rebuild)."""
        return DenseIndex(*self._args[:4], v)

    def query(self, rows: np.ndarray, k: int, own: np.ndarray | None = None) -> np.ndarray:
        rows = np.asarray(rows, np.int64)
        px, py, gx, gy, v = self._args
        if k == 1 and own is not None:
            # first the vectorised least reduced cost of each robot; the robots whose own goal
            # is not the least then get the argmin
            second = np.empty(rows.shape[0])
            own = np.ascontiguousarray(own, np.int64)
            _least_reduced(px[rows], py[rows], gx, gy, own, v, second)
            out = own.reshape(-1, 1).copy()
            odd = np.flatnonzero(second < 0.0)
            if odd.shape[0]:
                out[odd] = _dense_query(px, py, gx, gy, v, rows[odd], 1, own[odd])
            return out
        own = np.zeros(0, np.int64) if own is None else np.ascontiguousarray(own, np.int64)
        return _dense_query(px, py, gx, gy, v, rows, k, own)


@numba.njit(cache=True)
def _least_reduced(px, py, gx, gy, x, v, second):
    """Each robot's least reduced cost over every goal, relative to its own goal x (n,):
    second[i] = min_j (c_ij - v_j) - (c(i, x_i) - v(x_i)) (<= 0; < 0 when another goal is
    better; inf for a free robot, x_i < 0). Written as a_i + b_j - 2 p_i . g_j with
    a_i = |p_i|^2 - u_i and b_j = |g_j|^2 - v_j, four goals per pass over the robots (the
    running minima elementwise vectorise); coordinates centred by the caller, so no digits
    are lost."""
    n = px.shape[0]
    m = gx.shape[0]
    a = np.empty(n)
    qx = np.empty(n)
    qy = np.empty(n)
    for i in range(n):
        k = x[i]
        if k < 0:
            a[i] = np.inf
        else:
            u = _c(px, py, gx, gy, i, k) - v[k]
            a[i] = px[i] * px[i] + py[i] * py[i] - u
        qx[i] = -2.0 * px[i]
        qy[i] = -2.0 * py[i]
        second[i] = np.inf
    b = np.empty(m)
    for j in range(m):
        b[j] = gx[j] * gx[j] + gy[j] * gy[j] - v[j]
    j = 0
    while j + 4 <= m:
        b0, b1, b2, b3 = b[j], b[j + 1], b[j + 2], b[j + 3]
        x0, x1, x2, x3 = gx[j], gx[j + 1], gx[j + 2], gx[j + 3]
        y0, y1, y2, y3 = gy[j], gy[j + 1], gy[j + 2], gy[j + 3]
        for i in range(n):
            ai = a[i]
            ex = qx[i]
            ey = qy[i]
            h0 = ai + b0 + ex * x0 + ey * y0
            h1 = ai + b1 + ex * x1 + ey * y1
            h2 = ai + b2 + ex * x2 + ey * y2
            h3 = ai + b3 + ex * x3 + ey * y3
            second[i] = min(second[i], min(min(h0, h1), min(h2, h3)))
        j += 4
    while j < m:
        for i in range(n):
            second[i] = min(second[i], a[i] + b[j] + qx[i] * gx[j] + qy[i] * gy[j])
        j += 1


@numba.njit(cache=True)
def _dense_query(px, py, gx, gy, v, rows, k, own):
    n = rows.shape[0]
    m = gx.shape[0]
    out = np.empty((n, k), np.int64)
    bv = np.empty(k)
    bi = np.empty(k, np.int64)
    for r in range(n):
        i = rows[r]
        for t in range(k):
            bv[t] = np.inf
            bi[t] = -1
        skip = -1
        if own.shape[0]:
            skip = own[r]
            bv[0] = _c(px, py, gx, gy, i, skip) - v[skip]
            bi[0] = skip
        for j in range(m):
            val = _c(px, py, gx, gy, i, j) - v[j]
            if val < bv[k - 1] and j != skip:
                s = k - 1
                while s > 0 and bv[s - 1] > val:
                    bv[s] = bv[s - 1]
                    bi[s] = bi[s - 1]
                    s -= 1
                bv[s] = val
                bi[s] = j
        for t in range(k):
            out[r, t] = bi[t]
    return out


def power_nearest(
    px: np.ndarray,
    py: np.ndarray,
    gx: np.ndarray,
    gy: np.ndarray,
    v: np.ndarray,
    k: int,
    own: np.ndarray | None = None,
) -> np.ndarray:
    """(n, k) int64: each robot's k goals of least c_ij - v_j (:class:`PowerIndex`, all
    robots). px, py (n,) m, gx, gy (m,) m, v (m,) m^2, 1 <= k <= m, own as in
    :meth:`PowerIndex.query`."""
    if px.shape[0] == 0:
        return np.zeros((0, k), np.int64)
    return PowerIndex(px, py, gx, gy, v).query(np.arange(px.shape[0]), k, own)


@numba.njit(cache=True, inline="always")
def _box_gap(px, py, x0, y0, x1, y1):
    """Squared distance from (px, py) to the box [x0, x1] x [y0, y1]."""
    dx = max(0.0, max(x0 - px, px - x1))
    dy = max(0.0, max(y0 - py, py - y1))
    return dx * dx + dy * dy


def _quadric_fit(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """(6,) least-squares coefficients of z ~ c0 x^2 + c1 x y + c2 y^2 + c3 x + c4 y + c5
    (zeros when ill-posed). The normal equations are summed in a compiled loop on coordinates
    scaled to ~1 (no BLAS call: a loaded machine's BLAS threads made lstsq take 36 ms)."""
    if x.shape[0] < 6:
        return np.zeros(6)
    s = max(float(np.abs(x).max()), float(np.abs(y).max()), 1e-12)
    a, b = _quadric_moments(x / s, y / s, z)
    try:
        c = np.linalg.solve(a, b)
    except np.linalg.LinAlgError:
        return np.zeros(6)
    if not np.all(np.isfinite(c)):
        return np.zeros(6)
    return c / np.array([s * s, s * s, s * s, s, s, 1.0])


@numba.njit(cache=True)
def _quadric_moments(x, y, z):
    a = np.zeros((6, 6))
    b = np.zeros(6)
    f = np.empty(6)
    for i in range(x.shape[0]):
        f[0] = x[i] * x[i]
        f[1] = x[i] * y[i]
        f[2] = y[i] * y[i]
        f[3] = x[i]
        f[4] = y[i]
        f[5] = 1.0
        for r in range(6):
            b[r] += f[r] * z[i]
            for c in range(6):
                a[r, c] += f[r] * f[c]
    return a, b


@numba.njit(cache=True)
def _grid_build(qx, qy, hx, hy, r):
    """The search structure of :func:`_grid_query` for the points (hx, hy) (m,) with weights r
    and queries within the bounding box of (qx, qy).

    A quadtree on a bucket grid (G x G cells, G a power of two, over the points' and the
    queries' bounding box, about one point per cell). Every node holds a plane fitted to its
    points' weights, r_j <= alpha + 2 a . h_j + rho (a least-squares fit, rho the largest
    excess), so that a node whose box B is at squared distance D from q + a offers no less
    than D - 2 a . q - |a|^2 - alpha - rho: tight however far the weights span, as long as
    they are smooth (the prices' rest after the quadric). A query scans its own cell, then
    climbs: at each level the three siblings of its node that can beat the k-th best so far
    are searched depth first."""
    m = hx.shape[0]
    x0 = min(hx.min(), qx.min())
    y0 = min(hy.min(), qy.min())
    x1 = max(hx.max(), qx.max())
    y1 = max(hy.max(), qy.max())
    gw = max(hx.max() - hx.min(), 1e-9)
    gh = max(hy.max() - hy.min(), 1e-9)
    h = max(np.sqrt(gw * gh / m), 1e-9)
    while ((x1 - x0) / h + 1) * ((y1 - y0) / h + 1) > 4 * m + 16:
        h *= 1.5
    side = max(int((x1 - x0) / h) + 1, int((y1 - y0) / h) + 1)
    levels = 0
    while (1 << levels) < side:
        levels += 1
    g = 1 << levels
    # node (l, ix, iy) of level l (cells of 2^l x 2^l) is at off[l] + iy * (g >> l) + ix
    off = np.zeros(levels + 2, np.int64)
    for lv in range(levels + 1):
        off[lv + 1] = off[lv] + (g >> lv) * (g >> lv)
    total = off[levels + 1]
    start = np.zeros(g * g + 1, np.int64)
    cell = np.empty(m, np.int64)
    for j in range(m):
        c = min(int((hy[j] - y0) / h), g - 1) * g + min(int((hx[j] - x0) / h), g - 1)
        cell[j] = c
        start[c + 1] += 1
    for c in range(g * g):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    items = np.empty(m, np.int64)
    for j in range(m):
        items[fill[cell[j]]] = j
        fill[cell[j]] += 1
    # per node: sums for the plane fit, then the plane and its excess
    s0 = np.zeros(total)
    sx = np.zeros(total)
    sy = np.zeros(total)
    sxx = np.zeros(total)
    sxy = np.zeros(total)
    syy = np.zeros(total)
    sr = np.zeros(total)
    srx = np.zeros(total)
    sry = np.zeros(total)
    for j in range(m):  # the cells (level 0) from their points ...
        t = cell[j]
        s0[t] += 1.0
        sx[t] += hx[j]
        sy[t] += hy[j]
        sxx[t] += hx[j] * hx[j]
        sxy[t] += hx[j] * hy[j]
        syy[t] += hy[j] * hy[j]
        sr[t] += r[j]
        srx[t] += r[j] * hx[j]
        sry[t] += r[j] * hy[j]
    for lv in range(1, levels + 1):  # ... every other node from its four children
        side = g >> lv
        for iy in range(side):
            for ix in range(side):
                t = off[lv] + iy * side + ix
                for ch in range(4):
                    u = off[lv - 1] + (2 * iy + (ch >> 1)) * (2 * side) + 2 * ix + (ch & 1)
                    s0[t] += s0[u]
                    sx[t] += sx[u]
                    sy[t] += sy[u]
                    sxx[t] += sxx[u]
                    sxy[t] += sxy[u]
                    syy[t] += syy[u]
                    sr[t] += sr[u]
                    srx[t] += srx[u]
                    sry[t] += sry[u]
    alpha = np.zeros(total)
    ax = np.zeros(total)
    ay = np.zeros(total)
    rho = np.full(total, -np.inf)
    for t in range(total):
        if s0[t] == 0.0:
            continue
        mx = sx[t] / s0[t]
        my = sy[t] / s0[t]
        mr = sr[t] / s0[t]
        cxx = sxx[t] / s0[t] - mx * mx
        cxy = sxy[t] / s0[t] - mx * my
        cyy = syy[t] / s0[t] - my * my
        crx = srx[t] / s0[t] - mr * mx
        cry = sry[t] / s0[t] - mr * my
        det = cxx * cyy - cxy * cxy
        if s0[t] >= 3.0 and det > 1e-12 * (cxx + cyy) ** 2 and det > 0.0:
            bx_ = (cyy * crx - cxy * cry) / det  # r ~ mr + bx (hx - mx) + by (hy - my)
            by_ = (cxx * cry - cxy * crx) / det
            ax[t] = 0.5 * bx_
            ay[t] = 0.5 * by_
            alpha[t] = mr - bx_ * mx - by_ * my
        else:
            alpha[t] = mr
    for j in range(m):
        c = cell[j]
        cx = c % g
        cy = c // g
        for lv in range(levels + 1):
            t = off[lv] + (cy >> lv) * (g >> lv) + (cx >> lv)
            e = r[j] - alpha[t] - 2.0 * (ax[t] * hx[j] + ay[t] * hy[j])
            if e > rho[t]:
                rho[t] = e
    # one row per node, what a query reads of it together: alpha + rho (-inf: an empty node),
    # the plane's slope a and |a|^2
    node = np.empty((total, 4))
    for t in range(total):
        node[t, 0] = alpha[t] + rho[t]
        node[t, 1] = ax[t]
        node[t, 2] = ay[t]
        node[t, 3] = ax[t] * ax[t] + ay[t] * ay[t]
    return x0, y0, h, g, levels, off, start, items, node


@numba.njit(cache=True)
def _grid_query(x0, y0, h, g, levels, off, start, items, node, qx, qy, hx, hy, r, hs, k, own):
    """(n, k) int64: for each query point (qx, qy) (inside the built box) the k points
    (hx, hy) of least |h_j - q|^2 - r_j, best first. Exact. ``own`` (n,) int64: a point per
    query to start from (k = 1: returned unless another is strictly better), or empty.
    hs (m, 3): [hx, hy, r] of the points in cell order (items), what the cell scans read."""
    n = qx.shape[0]
    out = np.empty((n, k), np.int64)
    bv = np.empty(k)
    bi = np.empty(k, np.int64)
    stack = np.empty(4 * (levels + 2) * 4, np.int64)
    for i in range(n):
        px = qx[i]
        py = qy[i]
        # the search starts from the query's cell, or its own point's: the climb and the
        # siblings of the start cell's ancestors cover every node whatever the start, and the
        # own point's neighbours are where its competitors are
        sx = px
        sy = py
        for t in range(k):
            bv[t] = np.inf
            bi[t] = -1
        if own.shape[0]:
            j = own[i]
            dx = hx[j] - px
            dy = hy[j] - py
            bv[0] = dx * dx + dy * dy - r[j]
            bi[0] = j
            sx = hx[j]
            sy = hy[j]
        cx = max(0, min(int((sx - x0) / h), g - 1))
        cy = max(0, min(int((sy - y0) / h), g - 1))
        _scan_cell(cy * g + cx, px, py, hs, start, items, bv, bi, k, own, i)
        for lv in range(levels):
            # the siblings of (lv, cx >> lv, cy >> lv) under their parent
            sx0 = (cx >> (lv + 1)) << 1
            sy0 = (cy >> (lv + 1)) << 1
            for sib in range(4):
                nx_ = sx0 + (sib & 1)
                ny_ = sy0 + (sib >> 1)
                if nx_ == (cx >> lv) and ny_ == (cy >> lv):
                    continue
                top = 0
                stack[0] = lv
                stack[1] = nx_
                stack[2] = ny_
                top = 3
                while top > 0:
                    top -= 3
                    l2 = stack[top]
                    ix = stack[top + 1]
                    iy = stack[top + 2]
                    t = off[l2] + iy * (g >> l2) + ix
                    top_r = node[t, 0]
                    if top_r == -np.inf:
                        continue  # no points
                    ax = node[t, 1]
                    ay = node[t, 2]
                    size = h * (1 << l2)
                    bound = _box_gap(
                        px + ax,
                        py + ay,
                        x0 + ix * size,
                        y0 + iy * size,
                        x0 + (ix + 1) * size,
                        y0 + (iy + 1) * size,
                    )
                    bound -= 2.0 * (ax * px + ay * py) + node[t, 3]
                    bound -= top_r
                    if bound >= bv[k - 1]:
                        continue
                    if l2 == 0:
                        _scan_cell(iy * g + ix, px, py, hs, start, items, bv, bi, k, own, i)
                        continue
                    for ch in range(4):
                        stack[top] = l2 - 1
                        stack[top + 1] = 2 * ix + (ch & 1)
                        stack[top + 2] = 2 * iy + (ch >> 1)
                        top += 3
        for t in range(k):
            out[i, t] = bi[t]
    return out


@numba.njit(cache=True, inline="always")
def _scan_cell(c, px, py, hs, start, items, bv, bi, k, own, i):
    """Offer the points of cell c (hs (m, 3) [x, y, r] in cell order) to the sorted k-best
    buffer (bv values, bi indices); the query's own point (own[i], already in) is skipped."""
    skip = own[i] if own.shape[0] else -1
    for t in range(start[c], start[c + 1]):
        dx = hs[t, 0] - px
        dy = hs[t, 1] - py
        val = dx * dx + dy * dy - hs[t, 2]
        j = items[t]
        if val < bv[k - 1] and j != skip:
            s = k - 1
            while s > 0 and bv[s - 1] > val:
                bv[s] = bv[s - 1]
                bi[s] = bi[s - 1]
                s -= 1
            bv[s] = val
            bi[s] = j


@numba.njit(cache=True, inline="always")
def _c(px, py, gx, gy, i, j):
    dx = px[i] - gx[j]
    dy = py[i] - gy[j]
    return dx * dx + dy * dy


@numba.njit(cache=True)
def check(px, py, gx, gy, x, v, best, tol, violators):
    """The certificate for the best goals ``best`` (n,) of :func:`power_nearest` (k = 1):
    robot i is a violator when c(i, best_i) - v(best_i) < c(i, x_i) - v(x_i) - tol (or it is
    free, x_i = -1). Writes the violators into ``violators`` (n,) and returns (their count,
    the largest violation of the others, m^2: <= tol)."""
    n = px.shape[0]
    count = 0
    worst = 0.0
    for i in range(n):
        k = x[i]
        if k < 0:
            violators[count] = i
            count += 1
            continue
        b = best[i]
        gap = (_c(px, py, gx, gy, i, k) - v[k]) - (_c(px, py, gx, gy, i, b) - v[b])
        if gap > tol:
            violators[count] = i
            count += 1
        elif gap > worst:
            worst = gap
    return count, worst


@numba.njit(cache=True)
def certificate_scale(px, py, gx, gy, x, v):
    """The magnitude of the certificate's terms, m^2, for its round-off tolerance: the lifted
    distances add |p|^2, |g|^2 and max v - v; the reduced costs c and v."""
    n = px.shape[0]
    vmax = -np.inf
    vmin = np.inf
    for j in range(gx.shape[0]):
        vmax = max(vmax, v[j])
        vmin = min(vmin, v[j])
    big = 1e-300
    for i in range(n):
        k = x[i]
        if k < 0:
            continue
        h = abs(_c(px, py, gx, gy, i, k)) + abs(v[k])
        h += px[i] * px[i] + py[i] * py[i] + gx[k] * gx[k] + gy[k] * gy[k]
        big = max(big, h)
    return big + (vmax - vmin)


@numba.njit(cache=True)
def add_candidates(adj, deg, rows, cand):
    """Append the goals cand[r, :] to robot rows[r]'s candidates adj[rows[r], :deg] where not
    there yet (adj has room: the caller grows it). Returns how many were added."""
    added = 0
    for r in range(rows.shape[0]):
        i = rows[r]
        for t in range(cand.shape[1]):
            j = cand[r, t]
            present = False
            for s in range(deg[i]):
                if adj[i, s] == j:
                    present = True
                    break
            if not present:
                adj[i, deg[i]] = j
                deg[i] += 1
                added += 1
    return added


@numba.njit(cache=True)
def free_rows(x, y, rows):
    """Free the robots ``rows`` (their goals become free too)."""
    for r in range(rows.shape[0]):
        i = rows[r]
        if x[i] >= 0:
            y[x[i]] = -1
            x[i] = -1


@numba.njit(cache=True)
def free_infeasible(px, py, gx, gy, x, y, v, adj, deg, tol):
    """Free every robot whose goal is not (to ``tol``, m^2) its best candidate at the prices v:
    the augmenting paths need non-negative reduced costs on the candidate graph. Returns how
    many were freed."""
    n = px.shape[0]
    freed = 0
    for i in range(n):
        k = x[i]
        if k < 0:
            continue
        own = _c(px, py, gx, gy, i, k) - v[k]
        for t in range(deg[i]):
            j = adj[i, t]
            if _c(px, py, gx, gy, i, j) - v[j] < own - tol:
                y[k] = -1
                x[i] = -1
                freed += 1
                break
    return freed


@numba.njit(cache=True)
def greedy(px, py, gx, gy, x, y, v, adj, deg):
    """Every free robot takes its best candidate goal at the prices v if that goal is free
    (the first robot to ask gets it): dual feasible on the candidate graph, no price moves."""
    n = px.shape[0]
    for i in range(n):
        if x[i] >= 0:
            continue
        best = np.inf
        arg = -1
        for t in range(deg[i]):
            j = adj[i, t]
            h = _c(px, py, gx, gy, i, j) - v[j]
            if h < best:
                best = h
                arg = j
        if arg >= 0 and y[arg] < 0:
            x[i] = arg
            y[arg] = i


@numba.njit(cache=True, inline="always")
def _heap_push(keys, vals, size, key, val):
    """Push (key, val) on the binary min-heap keys[:size], vals[:size]; returns the new size."""
    k = size
    while k > 0:
        p = (k - 1) >> 1
        if keys[p] <= key:
            break
        keys[k] = keys[p]
        vals[k] = vals[p]
        k = p
    keys[k] = key
    vals[k] = val
    return size + 1


@numba.njit(cache=True, inline="always")
def _heap_pop(keys, vals, size):
    """Pop the least (key, val) of the heap; returns (key, val, new size)."""
    key = keys[0]
    val = vals[0]
    size -= 1
    last = keys[size]
    last_val = vals[size]
    k = 0
    while True:
        c = 2 * k + 1
        if c >= size:
            break
        if c + 1 < size and keys[c + 1] < keys[c]:
            c += 1
        if last <= keys[c]:
            break
        keys[k] = keys[c]
        vals[k] = vals[c]
        k = c
    keys[k] = last
    vals[k] = last_val
    return key, val, size


@numba.njit(cache=True)
def augment_all(px, py, gx, gy, x, y, v, adj, deg):
    """Insert every free robot by a sparse shortest augmenting path (module docstring).

    x (n,) goal per robot, y (m,) robot per goal (-1: free), v (m,) prices, adj (n, cap) /
    deg (n,) the candidate goals of each robot. Needs every assigned robot's goal to be its
    best candidate at v (reduced costs >= 0 on the candidate graph); keeps that. Returns
    (goals scanned, robots left without a path: 0 whenever the graph holds a perfect
    matching)."""
    n = px.shape[0]
    m = gx.shape[0]
    d = np.full(m, np.inf)
    pred = np.full(m, -1, np.int64)
    state = np.zeros(m, np.int8)  # 0 untouched, 1 labelled, 2 scanned
    touched = np.empty(m, np.int64)
    cap = 0
    for i in range(n):
        cap += deg[i]
    cap += m + 1
    keys = np.empty(cap)
    vals = np.empty(cap, np.int64)
    scans = 0
    stuck = 0
    for f in range(n):
        if x[f] >= 0:
            continue
        ntouch = 0
        size = 0
        # the least label of a free goal so far: a goal labelled above it can never be popped
        # before the search ends (labels only fall), so it is not pushed (the pops, and so the
        # path and the prices, are the same; the heap stays small)
        reach = np.inf
        for t in range(deg[f]):
            l = adj[f, t]
            h = _c(px, py, gx, gy, f, l) - v[l]
            if h < d[l]:
                if state[l] == 0:
                    state[l] = 1
                    touched[ntouch] = l
                    ntouch += 1
                d[l] = h
                pred[l] = f
                if y[l] < 0 and h < reach:
                    reach = h
                if h <= reach:
                    size = _heap_push(keys, vals, size, h, l)
        end = -1
        dmin = 0.0
        while size > 0:
            key, j, size = _heap_pop(keys, vals, size)
            if state[j] == 2 or key != d[j]:
                continue  # scanned already, or a stale entry (lowered after this push)
            if y[j] < 0:
                end = j
                dmin = key
                break
            state[j] = 2
            scans += 1
            i = y[j]
            base = _c(px, py, gx, gy, i, j) - v[j] - key
            for t in range(deg[i]):
                l = adj[i, t]
                if state[l] == 2:
                    continue
                h = _c(px, py, gx, gy, i, l) - v[l] - base
                if h < d[l]:
                    if state[l] == 0:
                        state[l] = 1
                        touched[ntouch] = l
                        ntouch += 1
                    d[l] = h
                    pred[l] = i
                    if y[l] < 0 and h < reach:
                        reach = h
                    if h <= reach and size < cap:
                        size = _heap_push(keys, vals, size, h, l)
        if end >= 0:
            # the goals scanned move their prices so that the path's edges become tight
            for t in range(ntouch):
                j = touched[t]
                if state[j] == 2:
                    v[j] += d[j] - dmin
            j = end
            while True:
                i = pred[j]
                y[j] = i
                j1 = j
                j = x[i]
                x[i] = j1
                if i == f:
                    break
        else:
            stuck += 1
        for t in range(ntouch):
            j = touched[t]
            d[j] = np.inf
            state[j] = 0
            pred[j] = -1
    return scans, stuck

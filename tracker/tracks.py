"""Robots from blobs: R/F pairing with the C LED, association to tracks, coasting
(docs/architecture.md section 5).

Geometry, in the robot's body frame (x forward, y left), metres: R = (-0.018, 0), F = (+0.018, 0)
always lit, C = (-0.018, +0.015) blinking the ID code. In arena metres (after undistortion and
the inverse homography) an R/F candidate is a pair of blobs ``led_spacing`` apart (+-
``spacing_tolerance``; C-F is 39 mm and LEDs of two robots that do not overlap are >= 43 mm apart,
so only R/F pairs pass). Its C blob, when lit, sits ``c_offset`` (15 mm) to the left of R, which
tells R from F. Without C the end is taken from the track's previous heading (continuity); a track
is only *born* from a pair with C beside it, so a lone blob or a pair of reflections at the wrong
spacing never becomes a robot, and every track has a heading from its first frame.

Tracks live in slots (arrays indexed by slot, ``alive`` marks the used ones) so that every step is
vectorised over tracks. Each frame: constant-velocity, constant-turn-rate prediction; gating
(a gate that grows with the time since the track was last seen); optimal assignment of pairs to
tracks (``scipy.optimize.linear_sum_assignment``); update of the matched tracks; unmatched tracks
coast and are dropped after ``max_coast`` seconds; unmatched pairs with C start new tracks.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields

import numpy as np
from numba import njit
from scipy.optimize import linear_sum_assignment

from tracker.grid import cell_lists, nearest_in_cells, nearest_within


@dataclass(frozen=True)
class TrackConfig:
    """Pairing, gating and coasting parameters (metres, seconds, radians)."""

    led_spacing: float = 0.036  # R-F distance
    spacing_tolerance: float = 0.0025  # accepted |distance - led_spacing|
    c_offset: float = 0.015  # C to the left of R, perpendicular to R->F
    c_tolerance: float = 0.003  # accepted distance of the C blob from where it should be
    gate: float = 0.015  # association gate for a track seen in the previous frame
    gate_speed: float = 0.25  # the gate grows by this speed times the time unseen (m/s)
    max_gate: float = 0.045  # never wider (a robot's radius)
    max_coast: float = 0.5  # a track unseen for longer is lost
    smoothing: float = 0.5  # weight of the newest velocity / turn-rate measurement
    birth_clearance: float = 0.05  # no new track this close to an existing one
    hot_coast: float = 0.2  # a track on a hot spot coasts this long before it takes the pair
    # a track without its pair is detected by one LED this close to where it predicts it
    # (< half the R-C distance: C is never taken for R)
    partial_gate: float = 0.005
    partial_c_gate: float = 0.010  # ... and its C this close to where the heading puts it
    partial_c_span: float = 0.0015  # ... at its distance from that LED (15 or 39 mm) +- this
    # a blob this close to where a pair's robot R would be if the pair were its C and F
    fc_tolerance: float = 0.005

    def __post_init__(self) -> None:
        if not 0 < self.spacing_tolerance < self.led_spacing:
            raise ValueError("need 0 < spacing_tolerance < led_spacing")
        if not (self.gate > 0 and self.max_gate >= self.gate and self.max_coast > 0):
            raise ValueError("need gate > 0, max_gate >= gate, max_coast > 0")
        if not 0 < self.smoothing <= 1:
            raise ValueError(f"smoothing must be in (0, 1], got {self.smoothing}")


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=np.float64), 2 * np.pi)


@dataclass(frozen=True)
class Pairs:
    """R/F candidates of one frame. ``ends`` (k, 2) blob indices (a, b); ``mid`` (k, 2) midpoints
    (m); ``axis`` (k,) direction a -> b (rad); ``c_side`` (k,) +1 C beside a (a is R, heading =
    axis), -1 C beside b (heading = axis + pi), 0 no C (or C on both sides: ambiguous);
    ``c_blob`` (k,) the C blob index or -1. ``c_a``/``c_b`` (k,) the blob where C would be if
    a / b were R, or -1; ``hot_a``/``hot_b`` (k,) that place holds a learned hot spot (nothing
    can be said about C there); ``hot_end`` (k,) an end of the pair is a hot-spot blob."""

    ends: np.ndarray
    mid: np.ndarray
    axis: np.ndarray
    c_side: np.ndarray
    c_blob: np.ndarray
    c_a: np.ndarray
    c_b: np.ndarray
    hot_a: np.ndarray
    hot_b: np.ndarray
    hot_end: np.ndarray

    def __len__(self) -> int:
        return int(self.ends.shape[0])


def _no_pairs() -> Pairs:
    i = np.zeros(0, np.int64)
    b = np.zeros(0, bool)
    return Pairs(np.zeros((0, 2), np.int64), np.zeros((0, 2)), np.zeros(0), i, i, i, i, b, b, b)


@njit(cache=True)
def _pair_search(xy, spacing, tolerance, c_offset, c_tolerance):
    """The R/F candidates among the blobs ``xy`` (m, 2) m (:func:`find_pairs`): ends (k, 2)
    int64 (a < b, sorted), midpoints (k, 2), axis a -> b (k,), the places C would be at
    (2k, 2: beside a for every pair, then beside b) and the blob nearest each place within
    ``c_tolerance`` (2k,), -1 none. A uniform grid of cells one pair length wide."""
    m = xy.shape[0]
    reach = spacing + tolerance
    cx, cy, gw, gh, head, nxt, x0, y0, size = cell_lists(xy, reach)
    # two passes, counting then storing: an array reassigned inside the loops would slow
    # every access in them
    k = 0
    for i in range(m):
        for gy in range(max(cy[i] - 1, 0), min(cy[i] + 2, gh)):
            for gx in range(max(cx[i] - 1, 0), min(cx[i] + 2, gw)):
                j = head[gy * gw + gx]
                while j >= 0:
                    if j > i:
                        dx, dy = xy[j, 0] - xy[i, 0], xy[j, 1] - xy[i, 1]
                        d = np.sqrt(dx * dx + dy * dy)
                        if d <= reach and abs(d - spacing) <= tolerance:
                            k += 1
                    j = nxt[j]
    ea = np.empty(k, np.int64)
    eb = np.empty(k, np.int64)
    k = 0
    for i in range(m):
        start = k
        for gy in range(max(cy[i] - 1, 0), min(cy[i] + 2, gh)):
            for gx in range(max(cx[i] - 1, 0), min(cx[i] + 2, gw)):
                j = head[gy * gw + gx]
                while j >= 0:
                    if j > i:
                        dx, dy = xy[j, 0] - xy[i, 0], xy[j, 1] - xy[i, 1]
                        d = np.sqrt(dx * dx + dy * dy)
                        if d <= reach and abs(d - spacing) <= tolerance:
                            ea[k], eb[k] = i, j
                            k += 1
                    j = nxt[j]
        # this blob's partners in ascending order (insertion sort: a handful)
        for p in range(start + 1, k):
            v = eb[p]
            q = p - 1
            while q >= start and eb[q] > v:
                eb[q + 1] = eb[q]
                q -= 1
            eb[q + 1] = v
    ends = np.empty((k, 2), np.int64)
    mid = np.empty((k, 2))
    axis = np.empty(k)
    expect = np.empty((2 * k, 2))
    idx = np.empty(2 * k, np.int64)
    for p in range(k):
        i, j = ea[p], eb[p]
        ends[p, 0], ends[p, 1] = i, j
        ax, ay, bx, by = xy[i, 0], xy[i, 1], xy[j, 0], xy[j, 1]
        dx, dy = bx - ax, by - ay
        d = np.sqrt(dx * dx + dy * dy)
        ux, uy = dx / d, dy / d
        # C beside a when a is R (left of a->b), beside b when b is R (right of a->b)
        expect[p, 0], expect[p, 1] = ax + c_offset * -uy, ay + c_offset * ux
        expect[k + p, 0], expect[k + p, 1] = bx - c_offset * -uy, by - c_offset * ux
        mid[p, 0], mid[p, 1] = 0.5 * (ax + bx), 0.5 * (ay + by)
        axis[p] = np.arctan2(uy, ux)
    for p in range(2 * k):
        idx[p] = nearest_in_cells(
            expect[p, 0], expect[p, 1], xy, c_tolerance, gw, gh, head, nxt, x0, y0, size
        )
    return ends, mid, axis, expect, idx


# C -> R in a frame where C -> F is the x axis: C (-18, 15) mm, F (18, 0), R (-18, 0) in the body
_FC = np.array([36.0, -15.0]) / np.hypot(36.0, -15.0)
_ROT_CR = np.array([[_FC[0], _FC[1]], [-_FC[1], _FC[0]]]) @ np.array([0.0, -1.0])


def _c_and_f(xy: np.ndarray, ends: np.ndarray, cfg: TrackConfig) -> np.ndarray:
    """(k,) bool: candidate pairs (blob indices ``ends`` (k, 2) into ``xy`` (m, 2) m) that are
    a robot's C and F (39 mm apart; an F whose blob merged with a reflection is pulled a few
    mm, into the R/F spacing), told by a third blob where that robot's R would then be: 15 mm
    from the C end, at 67 degrees from the C -> F axis (R -> C is perpendicular to R -> F).
    Such a pair taken as R/F put a track 9 mm and 19 degrees off its robot, which it followed
    from then on (issue 17, the paper show with seed 1207)."""
    a, b = xy[ends[:, 0]], xy[ends[:, 1]]
    u = b - a
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    cr = cfg.c_offset
    rc, rs = _ROT_CR
    # a is C, b is F: R = a + c_offset * (u turned); b is C, a is F: R = b + c_offset * (-u turned)
    turn = lambda v: np.column_stack([rc * v[:, 0] - rs * v[:, 1], rs * v[:, 0] + rc * v[:, 1]])  # noqa: E731
    r_at = np.concatenate([a + cr * turn(u), b + cr * turn(-u)])
    j = nearest_within(np.ascontiguousarray(xy), np.ascontiguousarray(r_at), cfg.fc_tolerance)
    k = ends.shape[0]
    # and that R is an R/F spacing from the F end (give or take the pull)
    f_end = np.concatenate([b, a])
    d = np.linalg.norm(xy[np.maximum(j, 0)] - f_end, axis=1)
    hit = (j >= 0) & (np.abs(d - cfg.led_spacing) <= cfg.spacing_tolerance + cfg.fc_tolerance)
    return hit[:k] | hit[k:]


def find_pairs(
    xy: np.ndarray,
    cfg: TrackConfig,
    hot: np.ndarray | None = None,
    in_hot_zone: Callable[[np.ndarray], np.ndarray] | None = None,
) -> Pairs:
    """All R/F candidate pairs among blobs at arena positions ``xy`` (m, 2) metres; ``hot`` (m,)
    bool marks blobs on learned hot spots, ``in_hot_zone`` tells which places (p, 2) lie in a
    hot spot's zone (``tracker.hotspots``): C cannot be read there."""
    m = xy.shape[0]
    if m < 2:
        return _no_pairs()
    hot = np.zeros(m, bool) if hot is None else np.asarray(hot, bool)
    ends, mid, axis, expect, idx = _pair_search(
        np.ascontiguousarray(xy, dtype=np.float64),
        cfg.led_spacing,
        cfg.spacing_tolerance,
        cfg.c_offset,
        cfg.c_tolerance,
    )
    if ends.shape[0] == 0:
        return _no_pairs()
    k = ends.shape[0]
    found = idx >= 0
    idx = np.where(found, idx, 0)
    on_hot = found & hot[idx]
    if in_hot_zone is not None:
        on_hot |= in_hot_zone(expect)
    found &= ~on_hot
    at_a, at_b = found[:k], found[k:]
    c_a = np.where(at_a, idx[:k], -1).astype(np.int64)
    c_b = np.where(at_b, idx[k:], -1).astype(np.int64)
    c_side = np.where(at_a & ~at_b, 1, np.where(at_b & ~at_a, -1, 0)).astype(np.int64)
    c_blob = np.where(c_side == 1, c_a, np.where(c_side == -1, c_b, -1)).astype(np.int64)
    out = Pairs(
        ends,
        mid,
        axis,
        c_side,
        c_blob,
        c_a,
        c_b,
        on_hot[:k],
        on_hot[k:],
        hot[ends].any(axis=1),
    )
    # a pair without a C beside it may be a robot's C and F (_c_and_f): dropped then
    no_c = (c_a < 0) & (c_b < 0)
    if no_c.any():
        fc = np.zeros(k, dtype=bool)
        fc[no_c] = _c_and_f(xy, ends[no_c], cfg)
        if fc.any():
            keep = ~fc
            out = Pairs(*(getattr(out, f.name)[keep] for f in fields(Pairs)))
    return out


@njit(cache=True)
def _gate_edges(pred, gate, mid):
    """The (track, pair) edges within the gate: rows, cols (e,) int64 and distances (e,) m, of
    predicted track positions ``pred`` (n, 2) with gates ``gate`` (n,) and pair midpoints
    ``mid`` (k, 2); plus each row's and each column's edge count."""
    n, k = pred.shape[0], mid.shape[0]
    rows = np.empty(n * k, np.int64)
    cols = np.empty(n * k, np.int64)
    dist = np.empty(n * k)
    per_row = np.zeros(n, np.int64)
    per_col = np.zeros(k, np.int64)
    e = 0
    for i in range(n):
        for j in range(k):
            dx, dy = pred[i, 0] - mid[j, 0], pred[i, 1] - mid[j, 1]
            d = np.sqrt(dx * dx + dy * dy)
            if d <= gate[i]:
                rows[e], cols[e], dist[e] = i, j, d
                per_row[i] += 1
                per_col[j] += 1
                e += 1
    return rows[:e], cols[:e], dist[:e], per_row, per_col


def _assign(
    pred: np.ndarray, gate: np.ndarray, mid: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Optimal assignment of pairs (midpoints ``mid`` (k, 2) m) to tracks (predicted at
    ``pred`` (n, 2) m, gates ``gate`` (n,) m): the most matches within the gates, then the
    smallest summed distance. (rows, cols, distances) of the matches. Robots are far apart
    next to the gates, so most tracks have one pair in reach and that pair no other track:
    those are matched directly; ``linear_sum_assignment`` solves the few contested ones (the
    dense problem restricted to the tracks and pairs with an edge has the same optimum)."""
    rows, cols, dist, per_row, per_col = _gate_edges(pred, gate, mid)
    alone = (per_row[rows] == 1) & (per_col[cols] == 1)
    if alone.all():
        return rows, cols, dist
    r_sub = np.unique(rows[~alone])
    c_sub = np.unique(cols[~alone])
    big = 1e6
    cost = np.full((r_sub.size, c_sub.size), big)
    hard = ~alone
    cost[np.searchsorted(r_sub, rows[hard]), np.searchsorted(c_sub, cols[hard])] = dist[hard]
    ri, ci = linear_sum_assignment(cost)
    ok = cost[ri, ci] < big
    ri, ci = ri[ok], ci[ok]
    return (
        np.concatenate([rows[alone], r_sub[ri]]),
        np.concatenate([cols[alone], c_sub[ci]]),
        np.concatenate([dist[alone], cost[ri, ci]]),
    )


@njit(cache=True)
def _predict(pos, vel, theta, omega, t_seen, t):
    """TrackManager.predict compiled: positions (n, 2) and unwrapped headings (n,) at ``t``."""
    n = pos.shape[0]
    out = np.empty((n, 2))
    heading = np.empty(n)
    for i in range(n):
        dt = t - t_seen[i]
        speed = vel[i, 0] * np.cos(theta[i]) + vel[i, 1] * np.sin(theta[i])
        half = 0.5 * omega[i] * dt
        x = half / np.pi
        y = np.pi * (x if x != 0.0 else 1.0e-20)  # numpy's sinc
        chord = speed * dt * (np.sin(y) / y)
        d = theta[i] + half
        out[i, 0] = pos[i, 0] + chord * np.cos(d)
        out[i, 1] = pos[i, 1] + chord * np.sin(d)
        heading[i] = theta[i] + omega[i] * dt
    return out, heading


class TrackManager:
    """Slots of tracks: position (m), velocity (m/s), heading (rad), turn rate (rad/s), last-seen
    time (s). See the module docstring for one frame's steps."""

    def __init__(self, config: TrackConfig | None = None, capacity: int = 16) -> None:
        self.cfg = config or TrackConfig()
        self._alloc(capacity)
        self.pairs = _no_pairs()
        self.pair_slot = np.zeros(0, dtype=np.int64)
        self.seen = np.zeros(capacity, dtype=bool)
        self.partial = np.zeros(capacity, dtype=bool)  # detected by one end this frame
        self._born_pairs = np.zeros(0, dtype=np.int64)

    def _alloc(self, capacity: int) -> None:
        self.capacity = capacity
        self.alive = np.zeros(capacity, dtype=bool)
        self.pos = np.zeros((capacity, 2))
        self.vel = np.zeros((capacity, 2))
        self.theta = np.zeros(capacity)
        self.omega = np.zeros(capacity)
        self.t_seen = np.zeros(capacity)
        self.born = np.zeros(capacity)

    def grow(self, capacity: int) -> None:
        old = {k: getattr(self, k) for k in ("alive", "pos", "vel", "theta", "omega", "t_seen")}
        old["born"] = self.born
        self._alloc(capacity)
        for k, v in old.items():
            getattr(self, k)[: v.shape[0]] = v

    def predict(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(capacity, 2) positions and (capacity,) headings of all slots predicted to time t:
        the robot drives along its heading (differential drive) at its current speed and turn
        rate, i.e. along a circular arc (exact chord: v dt sinc(w dt / 2) at theta + w dt / 2)."""
        pos, theta = _predict(self.pos, self.vel, self.theta, self.omega, self.t_seen, t)
        return pos, wrap_angle(theta)

    def step(
        self,
        t: float,
        xy: np.ndarray,
        hot: np.ndarray | None = None,
        in_hot_zone: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Process one frame's blobs ``xy`` (m, 2) arena metres at time ``t`` (s); ``hot`` (m,)
        bool blobs on learned hot spots (never start a track), ``in_hot_zone`` the places where C
        cannot be read (:func:`find_pairs`).

        Returns ``samples`` (capacity,) int8 C samples for the decoder (1 on, 0 off, -1 not seen
        or unknown), ``born`` slots started this frame, ``lost`` slots dropped this frame,
        ``used`` (m,) bool blobs that belong to a tracked robot. The frame's pairs stay in
        ``pairs``, the slot each one was matched to (or -1) in ``pair_slot``; ``seen`` (capacity,)
        bool marks the slots matched in this frame."""
        cfg = self.cfg
        pairs = find_pairs(xy, cfg, hot, in_hot_zone)
        self.pairs = pairs
        self.pair_slot = np.full(len(pairs), -1, dtype=np.int64)
        samples = np.full(self.capacity, -1, dtype=np.int8)
        used = np.zeros(xy.shape[0], dtype=bool)
        live = np.flatnonzero(self.alive)
        pred_pos, pred_theta = self.predict(t)
        matched_pairs = np.zeros(len(pairs), dtype=bool)
        if live.size and len(pairs):
            gate = np.minimum(cfg.gate + cfg.gate_speed * (t - self.t_seen[live]), cfg.max_gate)
            rows, cols, cost = _assign(pred_pos[live], gate, pairs.mid)
            # two tracks must not share a blob (a reflection next to a robot): keep the closer
            order = np.argsort(cost)
            rows, cols = rows[order], cols[order]
            blobs_used = pairs.ends[cols].ravel()
            if np.unique(blobs_used).size < blobs_used.size:  # rare: resolve in cost order
                taken = np.zeros(xy.shape[0], dtype=bool)
                keep = np.zeros(rows.size, dtype=bool)
                for n, j in enumerate(cols):
                    e = pairs.ends[j]
                    if not taken[e].any():
                        taken[e] = True
                        keep[n] = True
                rows, cols = rows[keep], cols[keep]
            slots = live[rows]
            self._update(slots, pairs, cols, t, pred_theta[slots], samples, used)
            matched_pairs[cols] = True
            self.pair_slot[cols] = slots
        # tracks without their pair: detected by one end (and C) when those are there
        self.partial = np.zeros(self.capacity, dtype=bool)
        unmatched = np.setdiff1d(live, self.pair_slot[self.pair_slot >= 0])
        if unmatched.size and xy.shape[0]:
            self._partial(unmatched, xy, hot, in_hot_zone, t, pred_pos, pred_theta, samples, used)
        # unmatched tracks coast; drop the ones unseen for too long
        lost = np.flatnonzero(self.alive & (t - self.t_seen > cfg.max_coast))
        born = self._births(pairs, matched_pairs, used, t)  # (lost slots are not reused yet)
        self.alive[lost] = False
        if samples.size < self.capacity:  # the slots grew for the births
            samples = np.concatenate([samples, np.full(self.capacity - samples.size, -1, np.int8)])
        if self.partial.size < self.capacity:  # the slots grew for the births
            pad = np.zeros(self.capacity - self.partial.size, dtype=bool)
            self.partial = np.concatenate([self.partial, pad])
        samples[born] = 1  # a track is born from a pair with C lit
        self.pair_slot[self._born_pairs] = born
        self.seen = self.alive & (self.t_seen == t)  # detected now (not coasting on a hot spot)
        return samples, born, lost, used

    def _update(
        self,
        slots: np.ndarray,
        pairs: Pairs,
        cols: np.ndarray,
        t: float,
        pred_theta: np.ndarray,
        samples: np.ndarray,
        used: np.ndarray,
    ) -> None:
        cfg = self.cfg
        axis = pairs.axis[cols]
        # front/back: the end that keeps the heading continuous, unless C is seen only beside
        # the other end (the track had it backwards) -- also when the heading's side is a hot
        # zone, where C cannot be seen: a blob (off the hot spots) at the other end's C place
        # is C (no other robot's LED can be there); a campaign episode had a track backwards
        # for 2 s beside a reflection, and its robot, driven the wrong way, hit a neighbour.
        # The C sample is read on the side the heading puts it: on, off, or unknown (a hot
        # spot there); a blob on the other side is a stray, not the C LED.
        cont = np.where(np.abs(wrap_angle(axis - pred_theta)) <= np.pi / 2, 1, -1)
        c_a, c_b = pairs.c_a[cols], pairs.c_b[cols]
        h_a, h_b = pairs.hot_a[cols], pairs.hot_b[cols]
        c_cont = np.where(cont == 1, c_a, c_b)
        h_cont = np.where(cont == 1, h_a, h_b)
        c_other = np.where(cont == 1, c_b, c_a)
        flip = (c_cont < 0) & (c_other >= 0)
        orient = np.where(flip, -cont, cont)
        c_used = np.where(flip, c_other, c_cont)
        sample = np.where(c_used >= 0, 1, np.where(h_cont & ~flip, -1, 0)).astype(np.int8)
        # an end on a hot spot: the LED merged with the reflection and its centroid is off.
        # The track keeps the pair (no new track there) but coasts, reading no C, until it has
        # coasted ``hot_coast``: then the measurement is better than the prediction.
        hot = pairs.hot_end[cols]
        sample[hot] = -1
        update = ~hot | (t - self.t_seen[slots] > cfg.hot_coast)
        used[pairs.ends[cols].ravel()] = True
        used[c_used[c_used >= 0]] = True
        samples[slots] = sample
        slots, cols, orient, axis = slots[update], cols[update], orient[update], axis[update]
        theta = wrap_angle(axis + np.where(orient == 1, 0.0, np.pi))
        mid = pairs.mid[cols]
        self._measured(slots, mid, theta, t)

    def _measured(self, slots: np.ndarray, mid: np.ndarray, theta: np.ndarray, t: float) -> None:
        """Tracks ``slots`` measured at ``t`` s at ``mid`` (k, 2) m, heading ``theta`` (k,) rad
        (wrapped): velocity and turn rate move ``smoothing`` of the way to the ones measured
        since their last detection, the pose is the measurement, ``t_seen`` is ``t``."""
        dt = np.maximum(t - self.t_seen[slots], 1e-6)
        a = self.cfg.smoothing
        v_meas = (mid - self.pos[slots]) / dt[:, None]
        w_meas = wrap_angle(theta - self.theta[slots]) / dt
        self.vel[slots] += a * (v_meas - self.vel[slots])
        self.omega[slots] += a * (w_meas - self.omega[slots])
        self.pos[slots] = mid
        self.theta[slots] = theta
        self.t_seen[slots] = t

    def _partial(
        self,
        slots: np.ndarray,
        xy: np.ndarray,
        hot: np.ndarray | None,
        in_hot_zone: Callable[[np.ndarray], np.ndarray] | None,
        t: float,
        pred_pos: np.ndarray,
        pred_theta: np.ndarray,
        samples: np.ndarray,
        used: np.ndarray,
    ) -> None:
        """Tracks ``slots`` whose R/F pair was not found this frame, detected by one end: a free
        blob (no track's, not a reflection) within ``partial_gate`` of where the prediction
        puts R (else F). A robot standing with one LED merged into a reflection (its centroid
        pulled off by 21 mm: no pair) keeps its track and its ID (issue 17: a robot stopped
        beside a glare patch coasted, was lost after 0.5 s and was never identified again).
        With R, C seen at its place (``partial_gate``) gives the heading (C -> R turned by
        -90 degrees) and the C sample 1; without C the heading is the prediction and the
        sample 0 (or unknown where ``in_hot_zone`` says an LED could merge). Updates the
        slots' pose, velocity, turn rate and ``t_seen``; marks the blobs ``used`` and the
        slots in ``partial``."""
        cfg = self.cfg
        free = ~used if hot is None else ~(used | np.asarray(hot, bool))
        idx = np.flatnonzero(free)
        if idx.size == 0:
            return
        pts = np.ascontiguousarray(xy[idx], dtype=np.float64)
        half = 0.5 * cfg.led_spacing

        def explain(centre: np.ndarray, heading: np.ndarray):
            """The blobs a robot at (centre (k, 2), heading (k,)) would show: R (else F) within
            partial_gate of its place, and C (or -1). Returns jr, jf, jc, R measured."""
            along = np.column_stack([np.cos(heading), np.sin(heading)])
            side = np.column_stack([-along[:, 1], along[:, 0]])
            jr = nearest_within(pts, centre - half * along, cfg.partial_gate)
            jf = nearest_within(pts, centre + half * along, cfg.partial_gate)
            jf[jr >= 0] = -1  # R first
            # R measured (or from F along the heading)
            r_meas = np.where(
                (jr >= 0)[:, None],
                pts[np.maximum(jr, 0)],
                pts[np.maximum(jf, 0)] - cfg.led_spacing * along,
            )
            # C near where the heading puts it (wider than the anchor's gate: a turn the
            # prediction missed swings C about the anchor), at its distance from the anchor
            jc = nearest_within(pts, r_meas + cfg.c_offset * side, cfg.partial_c_gate)
            anchor = np.where(jr >= 0, jr, jf)
            jc[(jc == anchor) | (anchor < 0)] = -1
            if (jc >= 0).any():
                span = np.where(jr >= 0, cfg.c_offset, np.hypot(cfg.led_spacing, cfg.c_offset))
                gap = np.linalg.norm(pts[np.maximum(jc, 0)] - pts[np.maximum(anchor, 0)], axis=1)
                # (1.5 mm: R is 36 mm from F, C 39 mm; centroids are good to a few tenths)
                jc[np.abs(gap - span) > cfg.partial_c_span] = -1
            return jr, jf, jc, r_meas

        th = pred_theta[slots]
        jr, jf, jc, r_meas = explain(pred_pos[slots], th)
        ok = (jr >= 0) | (jf >= 0)
        # A coasting robot has often stopped -- the planner stops a robot whose pose is not
        # fresh (docs/architecture.md section 13) -- while the prediction drives on at the last
        # speed. Driven on for 0.27 s at 0.13 m/s it put R on the F of a robot standing beside
        # a reflection (its R merged there), and the track jumped 36 mm ahead of the robot
        # (paper show seed 16). So the blobs are also explained by the robot where it was last
        # measured: where only that explains one, it is taken; where both do with places more
        # than partial_gate apart, only C (its span from the anchor) tells them apart, and
        # without C the track coasts rather than guess.
        # (every slot here coasts: a track detected this frame by its pair is not among them)
        th0 = wrap_angle(self.theta[slots])
        jr0, jf0, jc0, r0 = explain(self.pos[slots], th0)
        ok0 = (jr0 >= 0) | (jf0 >= 0)
        mid_p = r_meas + half * np.column_stack([np.cos(th), np.sin(th)])
        mid_0 = r0 + half * np.column_stack([np.cos(th0), np.sin(th0)])
        apart = np.linalg.norm(mid_p - mid_0, axis=1) > cfg.partial_gate
        both = ok & ok0 & apart
        take0 = ok0 & (~ok | (both & (jc0 >= 0) & (jc < 0)))
        ok &= ~(both & (jc < 0) & (jc0 < 0))
        ok |= take0
        jr, jf, jc = (
            np.where(take0, jr0, jr),
            np.where(take0, jf0, jf),
            np.where(take0, jc0, jc),
        )
        r_meas = np.where(take0[:, None], r0, r_meas)
        th = np.where(take0, th0, th)
        # (k, 2) m: where each track's robot is believed to be
        prior = np.where(take0[:, None], self.pos[slots], pred_pos[slots])
        if not ok.any():
            return
        slots, jr, jf, jc, th, r_meas = slots[ok], jr[ok], jf[ok], jc[ok], th[ok], r_meas[ok]
        prior = prior[ok]
        ahead = np.column_stack([np.cos(th), np.sin(th)])
        left = np.column_stack([-ahead[:, 1], ahead[:, 0]])
        c_at = r_meas + cfg.c_offset * left
        anchor = np.where(jr >= 0, jr, jf)
        # one blob for one track: the first in slot order keeps it
        taken = np.concatenate([anchor, jc[jc >= 0]])
        if np.unique(taken).size < taken.size:
            seen_blob: set[int] = set()
            keep = np.ones(slots.size, dtype=bool)
            for n in range(slots.size):
                mine = [int(anchor[n])] + ([int(jc[n])] if jc[n] >= 0 else [])
                if seen_blob.intersection(mine):
                    keep[n] = False
                else:
                    seen_blob.update(mine)
            slots, jr, jf, jc, anchor = slots[keep], jr[keep], jf[keep], jc[keep], anchor[keep]
            ahead, left, th, r_meas, c_at, prior = (
                ahead[keep],
                left[keep],
                th[keep],
                r_meas[keep],
                c_at[keep],
                prior[keep],
            )
        theta = th.copy()
        with_c = (jc >= 0) & (jr >= 0)
        if with_c.any():
            dc = pts[jc[with_c]] - r_meas[with_c]
            dc /= np.linalg.norm(dc, axis=1, keepdims=True)
            theta[with_c] = np.arctan2(-dc[:, 0], dc[:, 1])  # C -> R turned by -90 degrees
        f_c = (jc >= 0) & (jr < 0)
        if f_c.any():
            # F -> C points at theta + atan2(15, -36) (C sits at (-18, 15) mm, F at (18, 0))
            dfc = pts[jc[f_c]] - pts[jf[f_c]]
            theta[f_c] = np.arctan2(dfc[:, 1], dfc[:, 0]) - np.arctan2(
                cfg.c_offset, -cfg.led_spacing
            )
            hd = np.column_stack([np.cos(theta[f_c]), np.sin(theta[f_c])])
            r_meas[f_c] = pts[jf[f_c]] - cfg.led_spacing * hd
        # Without C one LED fixes the centre only to a circle of led_spacing / 2 about it: the
        # centre is taken where that circle comes nearest the believed one, the heading along
        # it. A robot driving along its heading gets the predicted pose; one turning on the
        # spot keeps its centre and the heading follows the LED. (Campaign seed 0, episode 45:
        # a robot turned 1 rad on the spot beside a reflection, R alone seen; the predicted
        # heading held, R's arc dragged the centre 21 mm off, the track turned suspect and
        # the robot was lost for good.)
        no_c = np.flatnonzero(jc < 0)
        if no_c.size:
            a = pts[anchor[no_c]]
            rel = prior[no_c] - a
            dist = np.linalg.norm(rel, axis=1)
            sure = dist > 0.25 * half  # the believed centre well off the LED: a direction
            if sure.any():
                k = no_c[sure]
                u = rel[sure] / dist[sure, None]
                is_r = jr[k] >= 0
                u = np.where(is_r[:, None], u, -u)  # R -> centre, centre -> F: the heading
                theta[k] = np.arctan2(u[:, 1], u[:, 0])
                r_meas[k] = np.where(is_r[:, None], a[sure], a[sure] - cfg.led_spacing * u)
                side = np.column_stack([-u[:, 1], u[:, 0]])
                c_at[k] = r_meas[k] + cfg.c_offset * side
        heading = np.column_stack([np.cos(theta), np.sin(theta)])
        mid = r_meas + half * heading
        sample = np.where(jc >= 0, 1, 0).astype(np.int8)
        if in_hot_zone is not None:
            masked = in_hot_zone(np.ascontiguousarray(c_at))
            sample[(jc < 0) & masked] = -1
        samples[slots] = sample
        used[idx[anchor]] = True
        used[idx[jc[jc >= 0]]] = True
        theta = wrap_angle(theta)
        self._measured(slots, mid, theta, t)
        self.partial[slots] = True

    def birth(self, t: float, poses: np.ndarray) -> np.ndarray:
        """New tracks at ``poses`` (k, 3) [x, y, theta] m / rad, at rest, seen at ``t`` s (a
        robot seen by R and C alone: the tracker's R-C detections); those within
        ``birth_clearance`` of a live track or of an earlier one of ``poses`` are left out.
        Returns their slots (the caller feeds their first C sample, lit, to the decoder)."""
        cfg = self.cfg
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        if poses.shape[0] == 0:
            return np.zeros(0, dtype=np.int64)
        keep = np.ones(poses.shape[0], dtype=bool)
        if self.alive.any():
            pos, _ = self.predict(t)
            d = np.linalg.norm(poses[:, None, :2] - pos[None, self.alive], axis=2)
            keep &= d.min(axis=1) > cfg.birth_clearance
        d = np.linalg.norm(poses[:, None, :2] - poses[None, :, :2], axis=2)
        keep &= ~np.tril(d <= cfg.birth_clearance, k=-1).any(axis=1)
        poses = poses[keep]
        if poses.shape[0] == 0:
            return np.zeros(0, dtype=np.int64)
        free_slots = np.flatnonzero(~self.alive)
        if free_slots.size < poses.shape[0]:
            self.grow(max(2 * self.capacity, self.capacity + poses.shape[0]))
            free_slots = np.flatnonzero(~self.alive)
        slots = free_slots[: poses.shape[0]]
        self.alive[slots] = True
        self.pos[slots] = poses[:, :2]
        self.vel[slots] = 0.0
        self.theta[slots] = wrap_angle(poses[:, 2])
        self.omega[slots] = 0.0
        self.t_seen[slots] = t
        self.born[slots] = t
        if self.seen.size < self.capacity:
            self.seen = np.concatenate([self.seen, np.zeros(self.capacity - self.seen.size, bool)])
        if self.partial.size < self.capacity:
            self.partial = np.concatenate(
                [self.partial, np.zeros(self.capacity - self.partial.size, bool)]
            )
        self.seen[slots] = True
        self.partial[slots] = True
        return slots

    def _births(self, pairs: Pairs, matched: np.ndarray, used: np.ndarray, t: float) -> np.ndarray:
        cfg = self.cfg
        if len(pairs):
            # C seen beside one end only (a hot zone at the other end's C place is no C)
            cand = np.flatnonzero(~matched & (pairs.c_side != 0) & ~pairs.hot_end)
        else:
            cand = np.zeros(0, np.int64)
        if cand.size:
            free = ~used[pairs.ends[cand]].any(axis=1) & ~used[pairs.c_blob[cand]]
            cand = cand[free]
        if cand.size and self.alive.any():
            pos, _ = self.predict(t)
            d = np.linalg.norm(pairs.mid[cand, None, :] - pos[None, self.alive, :], axis=2)
            cand = cand[d.min(axis=1) > cfg.birth_clearance]
        if cand.size > 1:
            # two candidates sharing a blob (reflections): keep the first of each cluster
            _, first = np.unique(pairs.ends[cand, 0], return_index=True)
            cand = cand[np.sort(first)]
        self._born_pairs = cand
        if cand.size == 0:
            return np.zeros(0, dtype=np.int64)
        free_slots = np.flatnonzero(~self.alive)
        if free_slots.size < cand.size:
            self.grow(max(2 * self.capacity, self.capacity + cand.size))
            free_slots = np.flatnonzero(~self.alive)
        slots = free_slots[: cand.size]
        self.alive[slots] = True
        self.pos[slots] = pairs.mid[cand]
        self.vel[slots] = 0.0
        self.theta[slots] = wrap_angle(
            pairs.axis[cand] + np.where(pairs.c_side[cand] == 1, 0, np.pi)
        )
        self.omega[slots] = 0.0
        self.t_seen[slots] = t
        self.born[slots] = t
        used[pairs.ends[cand].ravel()] = True
        used[pairs.c_blob[cand]] = True
        return slots

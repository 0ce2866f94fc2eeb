"""Static hot spots: reflections the camera sees in the background, learned and then ignored.

A reflection of a lamp or a window on the arena floor is a bright blob like an LED, but it never
moves and never blinks. A blob that belongs to no tracked robot (a *stray*) and sits at the same
place (within ``radius``) in at least ``presence`` of the frames for ``learn_time`` seconds is
learned as a hot spot, with its extent (the blob's second moments, an ellipse: a glare patch or a
streak is larger than an LED). Its *zone* is that ellipse grown by ``reach`` standard deviations
plus an LED's radius (``led_margin``): an LED inside it merges with the reflection. From then on a
blob in a zone is flagged *hot*: it never starts a track, never makes an anonymous robot, and the
C LED cannot be read in a zone (its sample is unknown, an erasure for the decoder) -- but a
tracked robot driving over the spot keeps its track. C is unknown where an LED may have merged
with the reflection: in the zone of a spot whose own blob is missing or pulled off it this
frame, and in the bright core of a spot larger than an LED's blob (:meth:`HotSpots.masked`).

A robot standing still is not learned: its R and F blobs are ends of an R/F pair with a C LED
beside one of them, and every codeword lights C at least every 4 bits, so those blobs never stay
strays long enough (any blob at the end of such a pair restarts its count). The tracker also
restarts the count of the blobs at a pair's C places (C of a robot not yet identified) and of
every blob within 8 cm of where a robot off its track was last seen (``Tracker._near_lost_robots``:
a lost robot stands still where it was, and once its LEDs were learned it was never found
again). A hot spot not seen
for ``forget_time`` is forgotten (the lamp was switched off, a robot parked on it).

All positions in arena metres; vectorised over blobs and spots (a compiled grid search per
frame, ``tracker.grid``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from tracker.grid import nearest_within


@dataclass(frozen=True)
class HotSpotConfig:
    """Learning parameters (metres, seconds, fraction)."""

    radius: float = 0.0015  # a blob this close to a spot is the same spot
    reach: float = 3.0  # zone: standard deviations of the spot's extent ...
    led_margin: float = 0.008  # ... plus this (an LED blob's radius and a little)
    learn_time: float = 2.0  # a stray spot present this long is learned
    presence: float = 0.8  # ... in at least this fraction of the frames
    forget_time: float = 1.0  # a spot (candidate or learned) unseen this long is forgotten
    max_spots: int = 4096  # candidates kept at most (the oldest are dropped first)
    raster: float = 0.0005  # m: cell of the raster the zones are looked up in
    # m: a spot's own blob this close to it is the reflection alone (nothing merged into it);
    # an LED merging in pulls the centroid off by millimetres
    clean: float = 0.002
    # standard deviations: the bright core of a spot larger than an LED's blob (a glare
    # patch), where a lit LED merges into it without moving its blob; C is unknown there
    core: float = 2.0

    def __post_init__(self) -> None:
        if not (self.radius > 0 and self.learn_time > 0 and self.forget_time > 0):
            raise ValueError("radius, learn_time and forget_time must be > 0")
        if not 0 < self.presence <= 1 or self.max_spots < 1:
            raise ValueError("presence must be in (0, 1] and max_spots >= 1")


class HotSpots:
    """Candidate and learned static spots (module docstring)."""

    def __init__(self, config: HotSpotConfig | None = None) -> None:
        self.cfg = config or HotSpotConfig()
        self.xy = np.zeros((0, 2))  # (k, 2) spot positions, m
        self.cov = np.zeros((0, 3))  # (k, 3) [xx, yy, xy] extent, m^2
        self.first = np.zeros(0)  # s: first seen (this streak)
        self.last = np.zeros(0)  # s: last seen
        self.frames = np.zeros(0, dtype=np.int64)  # frames seen in this streak
        self.learned = np.zeros(0, dtype=bool)
        self.blinked = np.zeros(0)  # s: last time it came back after a frame without it
        self._frame_times: list[float] = []  # recent frame stamps (presence denominators)
        self._zone_key: tuple[bytes, bytes] | None = None
        self._zone_cells = np.zeros(0, dtype=np.int64)
        self._raster_origin = np.zeros(2)
        self._raster_size = (0, 0)
        self._zones()
        self._merged_c, self._merged_r = self._zone_c, self._zone_r
        self._pulled = np.zeros((0, 2))  # (q, 2) m: spots' own blobs pulled off them (match)
        self._own_spots = np.zeros(0, dtype=bool)  # per learned spot: its blob seen (match)

    @property
    def spots(self) -> np.ndarray:
        """(h, 2) positions of the learned hot spots, m."""
        return self.xy[self.learned]

    def _zones(self) -> None:
        """Learned zones: centres, inverse zone matrices, bounding radii (cached per update).
        A zone's semi-axes are ``reach`` times the spot's standard deviations along its
        principal axes plus ``led_margin``."""
        cfg = self.cfg
        c = self.cov[self.learned]
        xx, yy, xy = c[:, 0], c[:, 1], c[:, 2]
        mean, diff = 0.5 * (xx + yy), 0.5 * (xx - yy)
        root = np.sqrt(diff * diff + xy * xy)
        lam1, lam2 = mean + root, np.maximum(mean - root, 0.0)
        ang = 0.5 * np.arctan2(2 * xy, xx - yy)
        a1 = cfg.reach * np.sqrt(np.maximum(lam1, 0.0)) + cfg.led_margin
        a2 = cfg.reach * np.sqrt(lam2) + cfg.led_margin
        cs, sn = np.cos(ang), np.sin(ang)
        # inverse of R diag(a1^2, a2^2) R^T
        i1, i2 = 1.0 / a1**2, 1.0 / a2**2
        self._zone_c = self.xy[self.learned]
        self._zone_inv = np.stack(
            [cs * cs * i1 + sn * sn * i2, sn * sn * i1 + cs * cs * i2, cs * sn * (i1 - i2)], axis=1
        )
        self._zone_r = a1
        # only a spot no larger than an LED's blob vouches that nothing merged into it: a lit
        # LED merging into it pulls its blob off by millimetres. A glare patch is split into
        # cores by the detector, and an LED merges into whichever core is nearest it (or
        # pulls a large blob by under ``clean``); its own blob stays put. Paper show seed 16:
        # a robot's lit C 17 mm inside a glare patch's 60 mm zone left the patch's blob 1.1 mm
        # off its spot; C read as off contradicted the code, the robot was anonymous for 10 s
        # -- within its bright core (``core`` standard deviations plus an LED's radius), where
        # the patch is bright enough to swallow an LED's core; further out a lit LED keeps a
        # core of its own (paper seed 6: a C 50-60 mm from that patch is read right)
        compact = cfg.reach * np.sqrt(np.maximum(lam1, 0.0)) <= cfg.led_margin
        b1 = cfg.core * np.sqrt(np.maximum(lam1, 0.0)) + cfg.led_margin
        b2 = cfg.core * np.sqrt(lam2) + cfg.led_margin
        j1, j2 = 1.0 / b1**2, 1.0 / b2**2
        core_inv = np.stack(
            [cs * cs * j1 + sn * sn * j2, sn * sn * j1 + cs * cs * j2, cs * sn * (j1 - j2)], axis=1
        )
        self._core_c, self._core_inv = self._zone_c[~compact], core_inv[~compact]
        key = (self._zone_c.tobytes(), self._zone_inv.tobytes())
        if key != self._zone_key:  # redraw only when the zones changed
            self._zone_key = key
            self._draw_raster()

    def in_zone(self, points: np.ndarray) -> np.ndarray:
        """(p,) bool: points (p, 2) m inside a learned hot spot's zone (a lookup in the sorted
        cells of a ``raster`` m grid that the zones cover, drawn when the zones change)."""
        cells = self._zone_cells
        if points.shape[0] == 0 or cells.size == 0:
            return np.zeros(points.shape[0], dtype=bool)
        w, h = self._raster_size
        return _in_cells(
            np.ascontiguousarray(points, dtype=np.float64),
            self._raster_origin,
            self.cfg.raster,
            w,
            h,
            cells,
        )

    def _draw_raster(self) -> None:
        """The cells (of a ``raster`` grid over the zones' bounding box) whose centres lie in a
        zone, as sorted linear indices."""
        self._zone_cells = np.zeros(0, dtype=np.int64)
        c = self._zone_c
        if c.shape[0] == 0:
            return
        step = self.cfg.raster
        r = self._zone_r
        lo = (c - r[:, None]).min(axis=0) - step
        hi = (c + r[:, None]).max(axis=0) + step
        w, h = (int(v) for v in np.ceil((hi - lo) / step))
        cells = []
        for k in range(c.shape[0]):  # a few spots, when they change
            i0 = np.maximum(np.floor((c[k] - r[k] - lo) / step).astype(np.int64), 0)
            i1 = np.minimum(np.ceil((c[k] + r[k] - lo) / step).astype(np.int64), [w, h])
            gx = lo[0] + (np.arange(i0[0], i1[0]) + 0.5) * step - c[k, 0]
            gy = lo[1] + (np.arange(i0[1], i1[1]) + 0.5) * step - c[k, 1]
            inv = self._zone_inv[k]
            q = (inv[0] * gx[None, :] ** 2 + inv[1] * gy[:, None] ** 2
                 + 2 * inv[2] * gx[None, :] * gy[:, None])  # fmt: skip
            yy, xx = np.nonzero(q <= 1.0)
            cells.append((yy + i0[1]) * w + (xx + i0[0]))
        self._zone_cells = np.unique(np.concatenate(cells))
        self._raster_origin = lo
        self._raster_size = (w, h)

    def blinking(self, xy: np.ndarray, t: float, within: float) -> np.ndarray:
        """(m,) bool: blobs at ``xy`` (m, 2) m on a candidate spot that came back after a frame
        without it at most ``within`` s before ``t`` (s): a blinking LED, not a reflection."""
        if xy.shape[0] == 0 or self.xy.shape[0] == 0:
            return np.zeros(xy.shape[0], dtype=bool)
        j = nearest_within(self.xy, np.ascontiguousarray(xy, dtype=np.float64), self.cfg.radius)
        return (j >= 0) & (self.blinked[np.maximum(j, 0)] >= t - within)

    def match(self, xy: np.ndarray) -> np.ndarray:
        """(m,) bool: the blobs at ``xy`` (m, 2) m that are a learned reflection this frame: per
        learned spot the blob nearest to it, when inside its zone (one blob per spot at most).
        Another blob in the zone is a light of its own beside the reflection (a robot's LED
        next to a glare patch: campaign issue 17 had a robot put down with its R LED 28 mm
        from a glare patch whose zone reached 35 mm; every blob in the zone was hot, so the
        robot never started a track nor counted as a robot, and was driven into).
        Also notes, for :meth:`masked`, the spots whose own blob is missing or has moved off
        the spot by more than ``clean`` this frame: something merged into them."""
        m = xy.shape[0]
        hot = np.zeros(m, dtype=bool)
        c, r = self._zone_c, self._zone_r
        self._merged_c, self._merged_r = c, r  # no blob: every spot may hide a merged LED
        self._own_spots = np.zeros(c.shape[0], dtype=bool)
        self._pulled = np.zeros((0, 2))
        if c.shape[0] == 0:
            return hot
        if m == 0:
            return hot
        pts = np.ascontiguousarray(xy, dtype=np.float64)
        j = nearest_within(pts, np.ascontiguousarray(c), float(r.max()))
        d = np.linalg.norm(pts[np.maximum(j, 0)] - c, axis=1)
        own = (j >= 0) & (d <= r)
        if own.any():
            zone = self.in_zone(pts[j[own]])
            hot[j[own][zone]] = True
            own[np.flatnonzero(own)[~zone]] = False
        self._own_spots = own
        merged = ~own | (d > self.cfg.clean)
        self._merged_c, self._merged_r = c[merged], r[merged]
        self._pulled = pts[j[own & (d > self.cfg.clean)]]
        return hot

    def masked(self, places: np.ndarray) -> np.ndarray:
        """(p,) bool: places (p, 2) m where a lit LED could not be seen as a blob of its own
        this frame: inside the zone of a learned spot whose own blob is missing or pulled off
        it (:meth:`match`, called first for the frame), or inside the bright core of a spot
        larger than an LED's blob (a glare patch: its blob is split into cores, and an LED
        merges into any of them): an LED there merged with the reflection. Elsewhere a zone
        whose reflection sits clean on its spot hides nothing: a C LED missing there is off.

        Also a place within ``led_margin`` of a spot's own blob that is pulled off it, inside
        the zone or not: an LED brighter than the reflection pulls the merged blob most of the
        way to itself. Paper show seed 8: a robot's C 14 mm from a glare spot, outside its
        zone; lit, it merged into a blob 3.6 mm from C's place, taken as the spot's own (hot,
        so not C), and C read as off contradicted the robot's code: suspect for good, its goal
        dropped, 10 s without it."""
        out = self.in_zone(places)
        core = self._in_core(places) if out.any() else np.zeros(places.shape[0], dtype=bool)
        pulled = self._pulled
        if pulled.shape[0] and places.shape[0]:
            near = np.linalg.norm(places[:, None, :] - pulled[None], axis=2)
            by_pull = (near <= self.cfg.led_margin).any(axis=1)
        else:
            by_pull = np.zeros(places.shape[0], dtype=bool)
        by_pull |= core
        if not out.any():
            return by_pull
        c, r = self._merged_c, self._merged_r
        if c.shape[0] == 0:
            return by_pull
        sel = np.flatnonzero(out)
        d = np.linalg.norm(places[sel, None, :] - c[None], axis=2)
        out[sel] = (d <= r[None]).any(axis=1)
        return out | by_pull

    def _in_core(self, places: np.ndarray) -> np.ndarray:
        """(p,) bool: places (p, 2) m inside the bright core of a learned spot larger than an
        LED's blob (``core`` standard deviations plus ``led_margin``; :meth:`_zones`)."""
        c, inv = self._core_c, self._core_inv
        if c.shape[0] == 0 or places.shape[0] == 0:
            return np.zeros(places.shape[0], dtype=bool)
        d = places[:, None, :] - c[None]  # (p, e, 2)
        q = (inv[None, :, 0] * d[..., 0] ** 2 + inv[None, :, 1] * d[..., 1] ** 2
             + 2 * inv[None, :, 2] * d[..., 0] * d[..., 1])  # fmt: skip
        return (q <= 1.0).any(axis=1)

    def update(
        self,
        t: float,
        xy: np.ndarray,
        stray: np.ndarray,
        robot_end: np.ndarray,
        cov: np.ndarray | None = None,
    ) -> None:
        """One frame at ``t`` (s): ``xy`` (m, 2) blobs, ``stray`` (m,) bool those no track used,
        ``robot_end`` (m,) bool those at the end of an R/F pair with a C LED beside it, ``cov``
        (m, 3) [xx, yy, xy] the blobs' extents in m^2 (only the strays' are read). A blob a
        track used (not stray) on a candidate keeps it lit (``blinking``) but is not counted: a
        robot driving over a reflection does not restart its learning."""
        cfg = self.cfg
        self._frame_times.append(t)
        while self._frame_times and self._frame_times[0] < t - cfg.learn_time - 1.0:
            self._frame_times.pop(0)
        # a learned spot with its own blob this frame (match(): the nearest blob in its zone,
        # also one an LED merged into, pulled off the spot) is there
        own = getattr(self, "_own_spots", np.zeros(0, dtype=bool))
        if own.size and own.size == int(self.learned.sum()):
            self.last[np.flatnonzero(self.learned)[own]] = t
        self._own_spots = np.zeros(0, dtype=bool)
        used = ~stray
        if used.any() and self.xy.shape[0]:
            # the light was there: a steady LED a track takes now and then does not blink
            ju = nearest_within(self.xy, np.ascontiguousarray(xy[used]), cfg.radius)
            self.last[ju[ju >= 0]] = t
        pts = xy[stray]
        pcov = np.zeros((pts.shape[0], 3)) if cov is None else cov[stray]
        reset = robot_end[stray]
        k = self.xy.shape[0]
        if pts.shape[0] and k:
            j = nearest_within(self.xy, np.ascontiguousarray(pts), cfg.radius)
            hit = j >= 0
        else:
            hit = np.zeros(pts.shape[0], dtype=bool)
            j = np.zeros(pts.shape[0], dtype=np.int64)
        js = j[hit]
        zones_changed = False  # the zones change only with the set of learned spots
        if js.size:
            # a spot seen again: count the frame (once), follow it slowly
            uniq, first = np.unique(js, return_index=True)
            src = np.flatnonzero(hit)[first]
            # candidates follow their blob slowly; learned spots stay put (they are static)
            move = ~self.learned[uniq]
            mu, ms = uniq[move], src[move]
            self.xy[mu] += 0.1 * (pts[ms] - self.xy[mu])
            self.cov[mu] += 0.1 * (pcov[ms] - self.cov[mu])
            self.frames[uniq] += 1
            # back after at least one frame without it (an LED's code blinks, a reflection
            # does not): kept through restarts, read by blinking()
            prev = self._frame_times[-2] if len(self._frame_times) > 1 else -np.inf
            self.blinked[uniq[self.last[uniq] < prev]] = t
            self.last[uniq] = t
            # a robot's LED on a candidate restarts its count; a learned spot stays learned (a
            # robot driving over a reflection unlearned it, and parked beside it the robot's
            # LED and the reflection merged into a blob read as an LED: issue 17)
            restart = uniq[reset[src] & ~self.learned[uniq]]
            self.first[restart] = t
            self.frames[restart] = 1
        # a blob at a robot's place is a candidate too (its count restarts every frame, it is
        # never learned): ``blinking`` then knows whether it blinks
        new = ~hit
        if np.any(new):
            m = int(new.sum())
            self.xy = np.concatenate([self.xy, pts[new]])
            self.cov = np.concatenate([self.cov, pcov[new]])
            self.first = np.concatenate([self.first, np.full(m, t)])
            self.last = np.concatenate([self.last, np.full(m, t)])
            self.frames = np.concatenate([self.frames, np.ones(m, dtype=np.int64)])
            self.learned = np.concatenate([self.learned, np.zeros(m, dtype=bool)])
            self.blinked = np.concatenate([self.blinked, np.full(m, -np.inf)])
        # learn the steady ones, forget the gone ones
        span = t - self.first
        times = np.asarray(self._frame_times)
        frames_in = len(times) - np.searchsorted(times, self.first)
        steady = (span >= cfg.learn_time) & (self.frames >= cfg.presence * frames_in)
        zones_changed |= bool((steady & ~self.learned).any())
        self.learned |= steady
        keep = t - self.last <= cfg.forget_time
        if keep.sum() > cfg.max_spots:
            keep &= self.last >= np.sort(self.last)[-cfg.max_spots]
        if not keep.all():
            zones_changed |= bool((self.learned & ~keep).any())
            for name in ("xy", "cov", "first", "last", "frames", "learned", "blinked"):
                setattr(self, name, getattr(self, name)[keep])
        if zones_changed:  # learned spots stay put: their zones are unchanged otherwise
            self._zones()


@njit(cache=True)
def _in_cells(points, origin, raster, w, h, cells):
    """(p,) bool: the ``raster`` m cell of each of ``points`` (p, 2) m, on the grid of ``w`` x
    ``h`` cells from ``origin`` (2,), is one of the sorted linear indices ``cells``."""
    out = np.zeros(points.shape[0], np.bool_)
    for k in range(points.shape[0]):
        fi = np.floor((points[k, 0] - origin[0]) / raster)
        fj = np.floor((points[k, 1] - origin[1]) / raster)
        if not (0.0 <= fi < w and 0.0 <= fj < h):  # (not finite: outside)
            continue
        key = np.int64(fj) * w + np.int64(fi)
        pos = min(np.searchsorted(cells, key), cells.size - 1)
        out[k] = cells[pos] == key
    return out

"""ID decoding of the blinking C LED (docs/architecture.md section 5), vectorised over track slots.

Every frame each track slot gives one C sample: 1 (C seen), 0 (the R/F pair seen, C not), or -1,
an *erasure* (the track was not seen: occluded, frame dropped). The C LED plays its cyclic codeword
of ``L`` bits, one bit every ``bit_period`` s (nominal; the robot's clock may drift by ~1 %), with
an unknown phase. Per slot:

1. **Bit clock.** A transition between two samples less than a bit apart puts a bit boundary
   between them. On every new transition the clock (phase and period, drift included) is refitted
   to the last ``transitions`` transitions: the clock that keeps every boundary inside its
   interval by the largest margin (a local grid of phases x periods around the current clock,
   then the exact middle of the feasible phase interval). A camera exposes for a while: a C
   LED on for part of the exposure is seen lit, so falling edges are seen late and rising ones
   early by up to half the exposure; the intervals are moved by half of ``exposure`` (late for
   falling, early for rising), which tells the right clock from the one half a bit off when
   the frames fall on the bit boundaries (both fit the bare intervals equally well). A
   phase-locked loop fails here: with two frames per bit its phase measurements are quantised
   to half a bit and jump by half a bit when a drifting boundary crosses a frame time. The
   phase is kept near the present with an integer bit counter ``k0``, so bit labels stay
   stable. At such a crossing two clocks fit equally well
   and count the last run one bit apart: a locked slot lets its code choose; a slot still
   decoding marks the crossing, waits for the bits after it before locking, and re-counts the run
   (one bit more or less) when only that makes its window a codeword.
2. **Bits.** Each sample is put into its bit ``label_delay`` frames after it arrived (the clock
   has settled by then) and is never re-binned; only samples in the central part of a bit count
   (the band narrows with the time since the last transition, for the unknown drift), and the two
   samples beside a dropped frame with a transition across it are not used. A bit is 1 or 0 by
   agreement of its samples, an erasure when it has none or they disagree.
3. **Match.** The last ``W = L + window_margin`` bits (erasures ignored) are compared with every
   rotation of every codeword by one matrix product; per slot the best code ``best_code`` at
   distance ``best_dist`` and the distance of the best *other* code ``runner_dist``. Locked slots
   whose window agrees with their code skip this (steady state: one dot product per slot).
4. **Lock.** Evidence for a code is unambiguous when ``best_dist == 0``, ``runner_dist >=
   min_margin`` and at least ``L`` bits were not erased; a slot locks a code after ``lock_windows``
   consecutive new-bit windows of such evidence for the same code, and only if no other slot holds
   it (a code belongs to at most one slot).
5. **Verify.** After a lock every sample near a bit centre, and every labelled bit, is checked
   against the locked code's prediction. One contradiction makes the slot ``suspect`` (its id is
   not published) until a whole window including that bit agrees again. Unambiguous evidence for
   another code repairs the lock: the slot takes that code (taking it from a suspect, coasting or
   contradicted holder), which is how two tracks that swapped robots swap their ids back;
   ``repairs`` counts such re-assignments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit


@dataclass(frozen=True)
class DecoderConfig:
    """Parameters of the bit clock, the matching window and the lock rule."""

    window_margin: int = 3  # bits in the matching window beyond the code length L
    lock_windows: int = 2  # consecutive unambiguous new-bit windows needed to lock
    min_margin: int = 2  # distance of the runner-up code needed for unambiguous evidence
    central: float = 0.4  # a sample counts when |position in its bit - 0.5| < central
    # the clock moves in small steps from its last estimate (one transition cannot tell a big
    # jump from a slow drift): candidate phases within +-phase_reach bits, periods within
    # +-period_reach (fraction) of the current ones, all inside nominal * (1 +- max_drift)
    phase_steps: int = 25  # (refined exactly afterwards)
    phase_reach: float = 0.3
    period_steps: int = 7
    period_reach: float = 0.003
    transitions: int = 12  # recent transitions the clock is fitted to
    ambiguity: float = 0.05  # clocks scoring within this fraction of a bit are a tie
    max_gap: float = 1.02  # transitions between samples up to this many bits apart are used
    label_delay: int = 2  # frames a sample waits before it is put into its bit (clock settles)
    check_central: float = 0.15  # a locked sample this near its bit centre is checked at once
    max_drift: float = 0.012  # largest clock drift searched (robots: up to 1 %)
    # s: the camera's exposure time. An LED on for part of the exposure is seen lit, so a
    # falling edge shows up to half an exposure late and a rising one as early; the transition
    # intervals are moved by exposure / 2 accordingly (0: an instantaneous camera)
    exposure: float = 0.0

    def __post_init__(self) -> None:
        if self.window_margin < 0 or self.lock_windows < 1 or self.min_margin < 1:
            raise ValueError("window_margin >= 0, lock_windows >= 1 and min_margin >= 1 required")
        if not self.exposure >= 0:
            raise ValueError(f"exposure must be >= 0 s, got {self.exposure}")
        if not 0 < self.central <= 0.5:
            raise ValueError(f"central must be in (0, 0.5], got {self.central}")


def _codes_array(codes: list[str]) -> np.ndarray:
    if not codes:
        raise ValueError("need at least one codeword")
    L = len(codes[0])
    for c in codes:
        if len(c) != L or set(c) - {"0", "1"}:
            raise ValueError(f"codewords must be binary strings of one length {L}, got {c!r}")
    return np.array([[ch == "1" for ch in c] for c in codes], dtype=np.uint8)


class CodeDecoder:
    """Per-slot C-LED decoding; slots are owned by the track manager (same indices).

    ``codes`` (M) binary strings of length L; ``bit_period`` nominal s per bit; ``frame_period``
    the camera's nominal s per frame (sets the sample history length).
    """

    def __init__(
        self,
        codes: list[str],
        bit_period: float,
        frame_period: float,
        config: DecoderConfig | None = None,
        capacity: int = 16,
    ) -> None:
        if not (bit_period > 0 and frame_period > 0):
            raise ValueError("bit_period and frame_period must be > 0")
        self.cfg = config or DecoderConfig()
        self.codes = _codes_array(codes)  # (M, L) uint8
        self.M, self.L = self.codes.shape
        self.W = self.L + self.cfg.window_margin
        self.bit_period = float(bit_period)
        self.frame_period = float(frame_period)
        # window table: row m*L + r is code m read from bit r on, W bits (oldest first), as +-1
        idx = (np.arange(self.L)[:, None] + np.arange(self.W)[None, :]) % self.L  # (L, W)
        self.table = (2.0 * self.codes[:, idx].reshape(self.M * self.L, self.W) - 1.0).astype(
            np.float32
        )
        c = self.cfg
        self._phase_steps = np.linspace(-c.phase_reach, c.phase_reach, c.phase_steps)
        self._period_steps = np.linspace(-c.period_reach, c.period_reach, c.period_steps)
        self.NT = self.cfg.transitions
        self.WB = self.W + 8
        self.H = int(math.ceil((self.W + 2) * bit_period * (1 + self.cfg.max_drift) / frame_period))
        self.H += 2
        self.stamps = np.full(self.H, np.nan)  # ring of frame stamps
        self.ptr = 0  # next ring position to write
        self.frames = 0
        self.owner = np.full(self.M, -1, dtype=np.int64)  # slot holding each code, -1 none
        self.repairs = 0
        self.recounts = 0  # windows re-counted after an ambiguous crossing (see _try_recount)
        # how late a falling edge (how early a rising one) is seen, s
        self.edge_shift = 0.5 * self.cfg.exposure
        self._alloc(capacity)

    # ------------------------------------------------------------------ slot storage

    def _alloc(self, capacity: int) -> None:
        self.capacity = capacity
        self.samples = np.full((capacity, self.H), -1, dtype=np.int8)
        self.phase = np.zeros(capacity)  # s: time of the start of bit k0
        self.k0 = np.zeros(capacity, dtype=np.int64)
        self.period = np.full(capacity, self.bit_period)
        self.has_phase = np.zeros(capacity, dtype=bool)
        self.last_end = np.full(capacity, np.iinfo(np.int64).min)  # newest complete bit seen
        self.last_seen = np.full(capacity, -np.inf)  # stamp of the last non-erased sample
        self.last_value = np.full(capacity, -1, dtype=np.int8)  # and its value
        self.best_code = np.full(capacity, -1, dtype=np.int64)
        self.best_rot = np.zeros(capacity, dtype=np.int64)
        self.best_dist = np.full(capacity, 99, dtype=np.int64)
        self.runner_dist = np.full(capacity, 99, dtype=np.int64)
        self.nvalid = np.zeros(capacity, dtype=np.int64)
        self.cand = np.full(capacity, -1, dtype=np.int64)  # code of the current evidence streak
        self.streak = np.zeros(capacity, dtype=np.int64)
        self.lock_code = np.full(capacity, -1, dtype=np.int64)
        self.lock_rot = np.zeros(capacity, dtype=np.int64)  # rotation at bit lock_end
        self.lock_end = np.zeros(capacity, dtype=np.int64)
        self.suspect = np.zeros(capacity, dtype=bool)
        self.contra_bit = np.full(capacity, np.iinfo(np.int64).min)  # newest contradicting bit
        self.cross_bit = np.full(capacity, np.iinfo(np.int64).min)  # an ambiguous crossing
        self.trans_a = np.full((capacity, self.NT), np.nan)  # recent transitions: (t_a, t_b]
        self.trans_b = np.full((capacity, self.NT), np.nan)
        self.trans_s = np.zeros((capacity, self.NT))  # -1 falling edge, +1 rising
        self.trans_ptr = np.zeros(capacity, dtype=np.int64)
        self.bit_on = np.zeros((capacity, self.WB), dtype=np.int16)  # labelled samples per bit
        self.bit_off = np.zeros((capacity, self.WB), dtype=np.int16)
        self.bit_tag = np.full((capacity, self.WB), np.iinfo(np.int64).min)  # its bit index

    def grow(self, capacity: int) -> None:
        """Enlarge the slot arrays to ``capacity`` (existing slots keep their state)."""
        if capacity <= self.capacity:
            return
        old = {k: getattr(self, k) for k in _SLOT_FIELDS}
        self._alloc(capacity)
        for k, v in old.items():
            getattr(self, k)[: v.shape[0]] = v

    def reset(self, slots: np.ndarray) -> None:
        """Forget slots (a new track, or a lost one): erase history, release their codes."""
        slots = np.asarray(slots, dtype=np.int64)
        if slots.size == 0:
            return
        held = self.lock_code[slots]
        self.owner[held[held >= 0]] = -1
        fresh = CodeDecoder.__new__(CodeDecoder)
        fresh.H, fresh.bit_period, fresh.NT, fresh.WB = self.H, self.bit_period, self.NT, self.WB
        fresh._alloc(1)
        for k in _SLOT_FIELDS:
            getattr(self, k)[slots] = getattr(fresh, k)[0]

    # ------------------------------------------------------------------ per frame

    def push(self, stamp: float, samples: np.ndarray, active: np.ndarray) -> None:
        """Add one frame: ``samples`` (capacity,) int8 in {1, 0, -1}; ``active`` (capacity,) bool
        slots in use. Updates bit clocks, windows, matches, streaks, verification and locks."""
        samples = np.where(active, samples, -1).astype(np.int8)
        self.stamps[self.ptr] = stamp
        self.samples[:, self.ptr] = samples
        self.ptr = (self.ptr + 1) % self.H
        self.frames += 1
        had_phase = self.has_phase.copy()
        # a transition from the slot's previous sample (across an erased frame too, as long as
        # the two samples are less than a bit apart: then exactly one boundary lies between them)
        seen = samples >= 0
        gap = stamp - self.last_seen
        trans = (
            active
            & seen
            & (self.last_value >= 0)
            & (samples != self.last_value)
            & (gap > 0)
            & (gap < self.cfg.max_gap * self.bit_period)
        )
        if np.any(trans):
            rows = np.flatnonzero(trans)
            k = self.trans_ptr[rows]
            # the C LED reads lit when it was on at any instant of the exposure: a falling edge
            # is seen up to half an exposure late, a rising one up to half an exposure early
            self.trans_a[rows, k] = self.last_seen[rows]
            self.trans_b[rows, k] = stamp
            self.trans_s[rows, k] = np.where(samples[rows] == 0, -1.0, 1.0)
            self.trans_ptr[rows] = (k + 1) % self.NT
            self._update_clock(rows, stamp)
        # across missing frames the boundary may lie anywhere in the gap: the two samples beside
        # a gap with a change across it are not trusted for bits (an erasure costs less than a
        # wrong bit), however long the gap (a burst of dropped frames, a short occlusion)
        changed = (
            active
            & seen
            & (self.last_value >= 0)
            & (samples != self.last_value)
            & (gap > 1.5 * self.frame_period)
        )
        if np.any(changed):
            gapped = np.flatnonzero(changed)
            cur, prev = (self.ptr - 1) % self.H, (self.ptr - 2) % self.H
            self.samples[gapped, cur] = -1
            before = gapped[self.stamps[prev] == self.last_seen[gapped]]
            self.samples[before, prev] = -1
            # the older sample may be several frames back: find it in the ring
            rest = gapped[self.stamps[prev] != self.last_seen[gapped]]
            if rest.size:
                col = np.argmin(np.abs(self.stamps[None, :] - self.last_seen[rest, None]), axis=1)
                self.samples[rest, col] = -1
        self.last_seen[seen] = stamp
        self.last_value[seen] = samples[seen]
        self._check_now(stamp, samples)
        rows = np.flatnonzero(active & self.has_phase)
        fresh = np.flatnonzero(self.has_phase & ~had_phase)
        if rows.size:
            self._evaluate(rows, fresh)

    def _check_now(self, stamp: float, samples: np.ndarray) -> None:
        """Compare this frame's sample of every locked slot with its code's prediction: a sample
        in the middle of a bit that contradicts it makes the slot suspect at once, without
        waiting for the bit to be labelled (the earliest a swap can be noticed)."""
        rows = np.flatnonzero((self.lock_code >= 0) & (samples >= 0) & self.has_phase)
        if rows.size == 0:
            return
        x = (stamp - self.phase[rows]) / self.period[rows]
        fl = np.floor(x)
        mid = np.abs(x - fl - 0.5) < self.cfg.check_central
        K = self.k0[rows] + fl.astype(np.int64)
        pos = (self.lock_rot[rows] + (self.W - 1) + K - self.lock_end[rows]) % self.L
        expected = self.codes[self.lock_code[rows], pos]
        bad = mid & (expected != samples[rows])
        self.suspect[rows[bad]] = True
        self.contra_bit[rows[bad]] = np.maximum(self.contra_bit[rows[bad]], K[bad])

    def _update_clock(self, rows: np.ndarray, stamp: float) -> None:
        """Re-estimate the bit clock (phase, period) of ``rows`` from their last transitions.

        Each transition between frames t_a, t_b puts a bit boundary in (t_a, t_b]. The clock
        maximises the smallest margin by which every transition's nearest predicted boundary lies
        inside its interval (circularly): a local grid of phase offsets x periods around the
        current clock, then the exact middle of the feasible phase interval at the best period.
        Ties between periods (two frames per bit reveal the drift only when a boundary crosses a
        frame time) keep the previous period; an ambiguous crossing is resolved by the locked
        code or marked (:func:`_fit_clocks`, compiled: one pass per slot)."""
        cfg = self.cfg
        _fit_clocks(
            rows,
            stamp,
            self.trans_a,
            self.trans_b,
            self.trans_s,
            self.trans_ptr,
            self.has_phase,
            self.phase,
            self.k0,
            self.period,
            self.lock_code,
            self.lock_rot,
            self.lock_end,
            self.cross_bit,
            self.samples[:, (self.ptr - 1) % self.H],
            self.codes,
            self._phase_steps,
            self._period_steps,
            self.edge_shift,
            self.bit_period,
            cfg.max_drift,
            cfg.ambiguity * self.bit_period,
            self.W,
        )

    def _label(self, rows: np.ndarray, cols: np.ndarray) -> None:
        """Put the samples of ``rows`` at ring columns ``cols`` into their bits (current clock).
        A bit keeps its samples once labelled: later clock corrections do not re-bin the past."""
        _label_samples(
            rows,
            cols,
            self.stamps,
            self.samples,
            self.phase,
            self.period,
            self.k0,
            self.trans_b,
            self.trans_ptr,
            self.WB,
            self.cfg.central,
            self.cfg.max_drift,
            self.bit_on,
            self.bit_off,
            self.bit_tag,
        )

    def _evaluate(self, rows: np.ndarray, fresh: np.ndarray) -> None:
        cfg = self.cfg
        d = cfg.label_delay
        col = (self.ptr - 1 - d) % self.H  # the sample labelled now, d frames old
        if fresh.size:
            # a clock just found: label the whole history so far
            hist = (self.ptr + np.arange(self.H - d - 1)) % self.H
            self._label(fresh, hist)
        old = rows[~np.isin(rows, fresh)]
        if old.size:
            self._label(old, np.array([col]))
        t_label = self.stamps[col]
        if not np.isfinite(t_label):
            return
        # the windows of the slots with a new final bit, the distance of a locked slot's to
        # the predicted continuation of its code (compiled: _windows)
        sel, end, bits, nvalid, d_all = _windows(
            rows,
            t_label,
            self.k0,
            self.phase,
            self.period,
            self.last_end,
            self.bit_tag,
            self.bit_on,
            self.bit_off,
            self.lock_code,
            self.lock_rot,
            self.lock_end,
            self.table,
            self.W,
            self.WB,
            self.L,
        )
        rows = rows[sel]
        if rows.size == 0:
            return
        self.nvalid[rows] = nvalid
        locked = self.lock_code[rows] >= 0
        li = np.flatnonzero(locked)
        lr = rows[li]
        d_lock = d_all[li]
        # the full match against every codeword: slots decoding, and locked slots in doubt
        full = ~locked
        full[li] = (d_lock > 0) | self.suspect[lr]
        fi = np.flatnonzero(full)
        if fi.size:
            fr = rows[fi]
            fb = bits[fi]
            dot = fb @ self.table.T  # (f, M*L)
            nv = nvalid[fi]
            dist = np.rint((nv[:, None] - dot) / 2).astype(np.int64).reshape(-1, self.M, self.L)
            per_code = dist.min(axis=2)  # (f, M)
            best = np.argmin(per_code, axis=1)
            f_idx = np.arange(fi.size)
            d1 = per_code[f_idx, best]
            if self.M > 1:
                d2 = np.partition(per_code, 1, axis=1)[:, 1]
            else:
                d2 = np.full(fi.size, 99, dtype=np.int64)
            self.best_code[fr] = best
            self.best_rot[fr] = np.argmin(dist[f_idx, best], axis=1)
            self.best_dist[fr] = d1
            self.runner_dist[fr] = d2
            good = (d1 == 0) & (d2 >= cfg.min_margin) & (nv >= self.L)
            # a consistent window with too few bits (an occlusion) neither builds nor breaks
            # a streak
            hold = ~good & (d1 == 0) & (nv < self.L)
            same = good & (self.cand[fr] == best)
            self.streak[fr] = np.where(
                good, np.where(same, self.streak[fr] + 1, 1), np.where(hold, self.streak[fr], 0)
            )
            self.cand[fr] = np.where(good, best, np.where(hold, self.cand[fr], -1))
            retry = (d1 > 0) & (self.lock_code[fr] < 0)
            retry &= (self.cross_bit[fr] > end[fi] - self.W + 1) & (self.cross_bit[fr] <= end[fi])
            if np.any(retry):
                self._try_recount(fr[retry], fb[retry], end[fi][retry])
            # a bit slip of the clock: the same code fits at another rotation, re-anchor it
            in_full = full[li]
            lf = np.searchsorted(fi, li[in_full])  # positions of the locked-in-doubt rows in fi
            slip = good[lf] & (best[lf] == self.lock_code[lr[in_full]]) & (d_lock[in_full] > 0)
            sr = lr[in_full][slip]
            self.lock_rot[sr] = self.best_rot[sr]
            self.lock_end[sr] = end[li[in_full][slip]]
            dl = d_lock[in_full]
            dl[slip] = 0
            d_lock[in_full] = dl
        self.suspect[lr[d_lock > 0]] = True
        # clear only on a full agreeing window that includes the contradicting bit
        clear = (d_lock == 0) & (nvalid[li] >= self.L) & (end[li] >= self.contra_bit[lr])
        self.suspect[lr[clear]] = False
        self._relock(rows, end)

    def _try_recount(self, rows: np.ndarray, bits: np.ndarray, end: np.ndarray) -> None:
        """Slots still decoding whose window matches no code and holds an ambiguous crossing:
        try the window with one bit more, or one bit less, in the run before the crossing. If
        exactly one variant matches a code unambiguously, relabel the slot's older bits that
        way (rare: a loop over the slots concerned)."""
        W = self.W
        j = np.arange(W)[None, :]
        c = (self.cross_bit[rows] - (end - W + 1))[:, None]  # crossing column, (r, 1)
        ins = np.where(j < c - 1, j + 1, np.where(j == c - 1, c - 1, j))
        dele = np.where(j <= c - 1, j - 1, j)
        r2 = np.arange(rows.size)[:, None]
        variants = []
        for idx in (ins, dele):
            v = np.where(idx >= 0, bits[r2, np.clip(idx, 0, W - 1)], 0.0).astype(np.float32)
            nv = np.abs(v).sum(axis=1)
            dist = np.rint((nv[:, None] - v @ self.table.T) / 2).astype(np.int64)
            per = np.sort(dist.reshape(-1, self.M, self.L).min(axis=2), axis=1)
            d2 = per[:, 1] if self.M > 1 else np.full(rows.size, 99)
            variants.append((per[:, 0] == 0) & (d2 >= self.cfg.min_margin) & (nv >= self.L))
        for r in np.flatnonzero(variants[0] ^ variants[1]):
            slot = int(rows[r])
            self._shift_past(slot, int(self.cross_bit[slot]), 1 if variants[0][r] else -1)
            self.cross_bit[slot] = np.iinfo(np.int64).min
            self.recounts += 1

    def _shift_past(self, slot: int, cross: int, extra: int) -> None:
        """Relabel the bits of ``slot`` before bit ``cross``: ``extra`` = +1 inserts a copy of
        the bit before the crossing (the run had one bit more), -1 drops it (one bit less)."""
        none = np.iinfo(np.int64).min
        tag = self.bit_tag[slot].copy()
        on, off = self.bit_on[slot].copy(), self.bit_off[slot].copy()
        valid = tag != none
        new_tag = tag.copy()
        keep = valid.copy()
        if extra == 1:
            new_tag[valid & (tag < cross)] -= 1
            dup = np.flatnonzero(valid & (tag == cross - 1))
        else:
            keep &= tag != cross - 1
            new_tag[valid & (tag < cross - 1)] += 1
            dup = np.zeros(0, dtype=np.int64)
        self.bit_tag[slot] = none
        self.bit_on[slot] = 0
        self.bit_off[slot] = 0
        entries = [(int(new_tag[k]), on[k], off[k]) for k in np.flatnonzero(keep)]
        entries += [(cross - 1, on[k], off[k]) for k in dup]
        for t, a, b in sorted(entries):  # oldest first: newer bits win a shared cell
            cell = t % self.WB
            self.bit_tag[slot, cell], self.bit_on[slot, cell], self.bit_off[slot, cell] = t, a, b

    def _relock(self, rows: np.ndarray, end: np.ndarray) -> None:
        want = (self.streak[rows] >= self.cfg.lock_windows) & (
            self.cand[rows] != self.lock_code[rows]
        )
        # an ambiguous crossing in the last bits: the bits after it may be counted one off the
        # ones before; wait until they confirm the window (or _try_recount corrects it)
        want &= ~(self.cross_bit[rows] >= end - 2)
        # requests are rare (a new robot, a swap): a short loop over them
        for i, e in zip(rows[want], end[want], strict=True):
            c = self.cand[i]
            j = self.owner[c]
            if j >= 0 and j != i:
                j_doubtful = (
                    self.suspect[j]
                    or self.last_seen[j] < self.last_seen[i]
                    or (self.streak[j] >= self.cfg.lock_windows and self.cand[j] != c)
                )
                if not j_doubtful:
                    continue  # a verified holder keeps its code; i stays unlocked
                self.lock_code[j] = -1
                self.suspect[j] = False
            old = self.lock_code[i]
            if old >= 0:
                self.owner[old] = -1
                self.repairs += 1
            self.owner[c] = i
            self.lock_code[i] = c
            self.lock_rot[i] = self.best_rot[i]
            self.lock_end[i] = e
            self.suspect[i] = False
            self.contra_bit[i] = np.iinfo(np.int64).min

    # ------------------------------------------------------------------ queries

    def published(self) -> np.ndarray:
        """(capacity,) bool: slots whose locked code may be published (locked, not suspect)."""
        return (self.lock_code >= 0) & ~self.suspect


_SLOT_FIELDS = (
    "samples",
    "phase",
    "k0",
    "period",
    "has_phase",
    "last_end",
    "last_seen",
    "last_value",
    "best_code",
    "best_rot",
    "best_dist",
    "runner_dist",
    "nvalid",
    "cand",
    "streak",
    "lock_code",
    "lock_rot",
    "lock_end",
    "suspect",
    "contra_bit",
    "cross_bit",
    "trans_a",
    "trans_b",
    "trans_s",
    "trans_ptr",
    "bit_on",
    "bit_off",
    "bit_tag",
)


@njit(cache=True)
def _fit_clocks(
    rows, stamp, trans_a, trans_b, trans_s, trans_ptr, has_phase, phase, k0, period, lock_code,
    lock_rot, lock_end, cross_bit, newest_sample, codes, phase_steps, period_steps, edge_shift,
    bit_period, max_drift, tol, W,
):  # fmt: skip
    """CodeDecoder._update_clock compiled, slot by slot (in place: ``phase``, ``k0``,
    ``period``, ``has_phase``, ``cross_bit``). For each slot of ``rows``:

    1. the transitions' intervals (t_a, t_b], moved by ``edge_shift`` s (late for a falling
       edge ``trans_s`` -1, early for a rising one), their middles and half widths; a slot
       without a clock starts one at its newest transition (bit k0 = 0, nominal period);
    2. the score of every candidate clock, phases ``phase + phase_steps * period`` x periods
       ``period (1 + period_steps)`` (clipped to the drift range): the smallest margin (s) by
       which a transition's nearest predicted boundary lies inside its interval; minus a
       small tie-break (keep the previous period, then the previous phase); the best, the
       first in (phase, period) order;
    3. an ambiguous crossing (the best clocks moved earlier and later by more than 1/8 bit
       score within ``tol`` s of each other and of the top): a slot still decoding marks
       the bit in ``cross_bit``; a locked slot takes the one under which the newest
       transition is one of its code's (``codes[lock_code]``) with the seen value
       ``newest_sample``;
    4. the exact middle of the feasible phase interval at the chosen period, re-anchored at
       the boundary nearest to ``stamp`` (k0 counts the bits skipped)."""
    nt = trans_a.shape[1]
    nf = phase_steps.size
    npp = period_steps.size
    L = codes.shape[1]
    lo_p = bit_period / (1.0 + max_drift)
    hi_p = bit_period / (1.0 - max_drift)
    c_tie = 1e-4 * bit_period
    mid = np.empty(nt)
    half = np.empty(nt)
    have = np.empty(nt, np.bool_)
    P = np.empty(npp)
    phi = np.empty(nf)
    score = np.empty((nf, npp))
    best_f = np.empty(nf)
    for a_i in range(rows.size):
        s = rows[a_i]
        for k in range(nt):
            sign = trans_s[s, k]
            a = trans_a[s, k] + sign * edge_shift
            b = trans_b[s, k] + sign * edge_shift
            have[k] = np.isfinite(a)
            mid[k] = 0.5 * (a + b) if have[k] else 0.0
            half[k] = 0.5 * (b - a) if have[k] else 0.0
        newest = (trans_ptr[s] - 1) % nt
        if not has_phase[s]:
            phase[s] = mid[newest]
            k0[s] = 0
            period[s] = bit_period
            has_phase[s] = True
        for p in range(npp):
            P[p] = min(max(period[s] * (1.0 + period_steps[p]), lo_p), hi_p)
        for f in range(nf):
            phi[f] = phase[s] + phase_steps[f] * period[s]
        # the grid: the phases innermost (the compiler vectorises them)
        for p in range(npp):
            per = P[p]
            for f in range(nf):
                best_f[f] = np.inf
            for k in range(nt):
                if have[k]:
                    m_k, h_k = mid[k], half[k]
                    for f in range(nf):
                        x = (m_k - phi[f]) / per
                        margin = h_k - np.abs(x - np.rint(x)) * per
                        best_f[f] = min(best_f[f], margin)
            for f in range(nf):
                tie = np.abs(period_steps[p]) + 1e-2 * np.abs(phase_steps[f])
                score[f, p] = best_f[f] - c_tie * tie
        # the best, the best moved earlier (fn, pn) and later (fq, pq), the first in order
        fi, pi, fn, pn, fq, pq = 0, 0, -1, 0, -1, 0
        for f in range(nf):
            for p in range(npp):
                v = score[f, p]
                if v > score[fi, pi]:
                    fi, pi = f, p
                if phase_steps[f] < -0.125 and (fn < 0 or v > score[fn, pn]):
                    fn, pn = f, p
                if phase_steps[f] > 0.125 and (fq < 0 or v > score[fq, pq]):
                    fq, pq = f, p
        if fn >= 0 and fq >= 0:
            s_neg, s_pos = score[fn, pn], score[fq, pq]
            top = score[fi, pi]
            if abs(s_neg - s_pos) < tol and max(s_neg, s_pos) >= top - tol:
                m = 0.5 * (trans_a[s, newest] + trans_b[s, newest])
                if lock_code[s] < 0:
                    # a slot still decoding: remember where its bit count may be off by one
                    cross_bit[s] = k0[s] + np.int64(np.rint((m - phi[fi]) / P[pi]))
                else:
                    code = codes[lock_code[s]]
                    # code position of the bit after the transition: lock_rot is the position
                    # of the oldest window bit at bit lock_end
                    at = lock_rot[s] + (W - 1) + k0[s] - lock_end[s]
                    after = newest_sample[s]
                    ok_n = _code_has_edge(code, at, m, phi[fn], P[pn], L, after)
                    ok_q = _code_has_edge(code, at, m, phi[fq], P[pq], L, after)
                    if ok_n and not ok_q:
                        fi, pi = fn, pn
                    elif ok_q and not ok_n:
                        fi, pi = fq, pq
        Pb = P[pi]
        phi0 = phi[fi]
        lo = -np.inf
        hi = np.inf
        for k in range(nt):
            if have[k]:
                n = np.rint((mid[k] - phi0) / Pb)
                lo = max(lo, mid[k] - half[k] - n * Pb)
                hi = min(hi, mid[k] + half[k] - n * Pb)
        phase[s] = 0.5 * (lo + hi)
        period[s] = Pb
        # re-anchor the phase at the boundary nearest to now (the periods pivot there),
        # counting the bits skipped so that bit labels stay the same
        j = np.int64(np.rint((stamp - phase[s]) / Pb))
        phase[s] += j * Pb
        k0[s] += j


@njit(cache=True, inline="always")
def _code_has_edge(code, at, m, phi, P, L, after):
    """Under the clock (phase ``phi``, period ``P``), the transition at ``m`` s falls on a
    boundary where the locked ``code`` (of length ``L``, position ``at`` at bit 0 of the
    clock's count) changes, to the seen value ``after``."""
    rot = at + np.int64(np.rint((m - phi) / P))
    e_now = code[rot % L]
    e_before = code[(rot - 1) % L]
    return e_now != e_before and e_now == after


@njit(cache=True)
def _windows(
    rows, t_label, k0, phase, period, last_end, bit_tag, bit_on, bit_off, lock_code, lock_rot,
    lock_end, table, W, WB, L,
):  # fmt: skip
    """The matching windows of CodeDecoder._evaluate, compiled. For each slot of ``rows`` the
    newest final bit ``end`` (the one before the bit the sample labelled now, at
    ``t_label`` s, falls in); the slots whose ``end`` moved since ``last_end`` (updated in
    place) are returned: their positions in ``rows`` (n,), ``end`` (n,), the window's last
    ``W`` bits oldest first (n, W) float32 (+1 on, -1 off, 0 erasure: a bit without samples
    or with as many on as off), ``nvalid`` (n,) bits not erased, and for a locked slot the
    distance of its window to its code's continuation (``table`` row lock_code * L + rot),
    -1 for the others."""
    r = rows.size
    sel = np.empty(r, np.int64)
    ends = np.empty(r, np.int64)
    bits = np.zeros((r, W), np.float32)
    nvalid = np.zeros(r, np.int64)
    dist = np.full(r, -1, np.int64)
    n = 0
    for a in range(r):
        s = rows[a]
        end = k0[s] + np.int64(np.floor((t_label - phase[s]) / period[s])) - 1
        if end == last_end[s]:
            continue
        last_end[s] = end
        sel[n], ends[n] = a, end
        nv = 0
        for j in range(W):
            K = end - W + 1 + j
            c = K % WB
            if bit_tag[s, c] == K:
                d = np.int64(bit_on[s, c]) - np.int64(bit_off[s, c])
                if d != 0:
                    bits[n, j] = 1.0 if d > 0 else -1.0
                    nv += 1
        nvalid[n] = nv
        if lock_code[s] >= 0:
            rot = (lock_rot[s] + (end - lock_end[s])) % L
            row = lock_code[s] * L + rot
            dot = np.float32(0.0)
            for j in range(W):
                dot += bits[n, j] * table[row, j]
            dist[n] = np.int64(np.rint((nv - dot) / 2))
        n += 1
    return sel[:n], ends[:n], bits[:n], nvalid[:n], dist[:n]


@njit(cache=True)
def _label_samples(
    rows, cols, stamps, samples, phase, period, k0, trans_b, trans_ptr, WB, central, max_drift,
    bit_on, bit_off, bit_tag,
):  # fmt: skip
    """CodeDecoder._label compiled: the samples of slots ``rows`` at ring columns ``cols`` put
    into their bits (``bit_on``/``bit_off`` counts, ``bit_tag`` the bit index in each cell)."""
    nt = trans_b.shape[1]
    for a in range(rows.size):
        s = rows[a]
        newest = trans_b[s, (trans_ptr[s] - 1) % nt]
        for b in range(cols.size):
            c = cols[b]
            t = stamps[c]
            v = samples[s, c]
            offs = (t - phase[s]) / period[s]
            if not np.isfinite(offs) or v < 0:
                continue
            fl = np.floor(offs)
            frac = offs - fl
            # far from the last transition the clock is extrapolated: an unknown drift (up to
            # max_drift) widens the band around a boundary where a sample is not trusted
            band = central
            ago = t - newest
            if ago < 0.0:
                ago = 0.0
            since = ago / period[s]
            if since == since:  # not NaN: the slot has seen a transition
                band = max(central - max_drift * since, 0.25)
            if not abs(frac - 0.5) < band:
                continue
            K = k0[s] + np.int64(fl)
            cell = K % WB
            if bit_tag[s, cell] != K:
                bit_on[s, cell] = 0
                bit_off[s, cell] = 0
                bit_tag[s, cell] = K
            if v == 1:
                bit_on[s, cell] += 1
            elif v == 0:
                bit_off[s, cell] += 1

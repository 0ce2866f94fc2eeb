"""Compiled (numba, cached on disk, GIL released) kernels of the realistic renderer
(simrobots.camera_effects.RealisticRenderer; docs/architecture.md section 14).

A realistic frame is a background from the bank plus the 8x8 JPEG blocks the LEDs touch. In
numpy the per-LED work (the point spread of every spot, sub-exposure by sub-exposure, scattered
into the touched blocks) cost ~40 ms a frame at 200 robots, most of it index arithmetic and
``bincount``; here each spot's separable profiles are evaluated once and its patch is added into
the block buffer directly, and the background bands are copied straight into the output frame
(one pass over the frame). The kernels release the GIL, so in the simulator the tracker's and
the planner's threads keep running while a frame renders.

Layouts: frames (H, W) uint8 row-major; the bank (k, Hp, Wp) uint8 padded to whole 8x8 blocks;
the block grid H8 x W8, block ``b`` at row ``b // W8``, column ``b % W8``; the exposure buffer
E (nb * 64,) float64, block ``i`` of the touched list at ``E[64 i : 64 (i + 1)]`` row-major.
"""

from __future__ import annotations

import math

import numba
import numpy as np

B = 8  # JPEG block size


@numba.njit(cache=True, nogil=True)
def mark_blocks(base: np.ndarray, reach: int, width: int, height: int, W8: int, mask: np.ndarray):
    """mask (H8 * W8,) bool: set the blocks within ``reach`` px (a box, clipped to the image)
    of the spot centres ``base`` (m, 2) int64 pixels (u, v)."""
    for i in range(base.shape[0]):
        u0 = min(max(base[i, 0] - reach, 0), width - 1) // B
        u1 = min(max(base[i, 0] + reach, 0), width - 1) // B
        v0 = min(max(base[i, 1] - reach, 0), height - 1) // B
        v1 = min(max(base[i, 1] + reach, 0), height - 1) // B
        for bv in range(v0, v1 + 1):
            for bu in range(u0, u1 + 1):
                mask[bv * W8 + bu] = True


@numba.njit(cache=True, nogil=True)
def expose_spots(
    E: np.ndarray,
    slot: np.ndarray,
    W8: int,
    width: int,
    height: int,
    base: np.ndarray,
    uv: np.ndarray,
    peak: np.ndarray,
    sigma: np.ndarray,
    Rc: int,
    bloom_uv: np.ndarray,
    bloom: np.ndarray,
    bloom_sigma: float,
    Rb: int,
) -> None:
    """Add every spot's exposure into the touched blocks E (module docstring).

    Spot i, centred on the pixel ``base[i]`` (m, 2) int64: its core over the (2 Rc + 1)^2 patch,
    the sum over the S sub-exposures of ``peak[s, i] * exp(-r^2 / (2 sigma[i]^2))`` around
    ``uv[s, i]`` ((S, m, 2) px; peak (S, m): the lit fraction times the peak exposure), and its
    bloom over the (2 Rb + 1)^2 patch, ``bloom[i] * exp(-r^2 / (2 bloom_sigma^2))`` around
    ``bloom_uv[i]``. Pixels off the image are dropped; ``slot`` (H8 * W8,) int64 gives the
    offset in E of every touched block (every pixel of the patches inside the image lies in
    one)."""
    m = base.shape[0]
    S = uv.shape[0]
    P = 2 * Rc + 1
    gu = np.empty((S, P))
    gv = np.empty((S, P))
    core = np.empty(P)
    Pb = 2 * Rb + 1
    hu = np.empty(Pb)
    hv = np.empty(Pb)
    kb = -0.5 / (bloom_sigma * bloom_sigma)
    for i in range(m):
        bu = base[i, 0]
        bv = base[i, 1]
        k = -0.5 / (sigma[i] * sigma[i])
        for s in range(S):
            _gauss(gu[s], bu - Rc - uv[s, i, 0], k, peak[s, i])
            _gauss(gv[s], bv - Rc - uv[s, i, 1], k, 1.0)
        for jv in range(P):
            y = bv - Rc + jv
            if y < 0 or y >= height:
                continue
            for j in range(P):
                acc = 0.0
                for s in range(S):
                    acc += gv[s, jv] * gu[s, j]
                core[j] = acc
            _add_row(E, slot, W8, y, bu - Rc, core, P, width, 1.0)
        if Rb <= 0 or bloom[i] <= 0.0:
            continue
        _gauss(hu, bu - Rb - bloom_uv[i, 0], kb, bloom[i])
        _gauss(hv, bv - Rb - bloom_uv[i, 1], kb, 1.0)
        for jv in range(Pb):
            y = bv - Rb + jv
            if 0 <= y < height:
                _add_row(E, slot, W8, y, bu - Rb, hu, Pb, width, hv[jv])


@numba.njit(cache=True, nogil=True, inline="always")
def _gauss(out, d0, k, scale):  # noqa: ANN001
    """out[j] = scale * exp(k (d0 + j)^2) for every j (k < 0), by the recurrence of the ratio
    of neighbouring terms (three exponentials per profile instead of one per pixel)."""
    if abs(k * (2.0 * d0 + 1.0)) > 600.0 or abs(2.0 * k) > 600.0:  # the ratios would overflow
        for j in range(out.shape[0]):
            d = d0 + j
            out[j] = scale * math.exp(k * d * d)
        return
    g = scale * math.exp(k * d0 * d0)
    r = math.exp(k * (2.0 * d0 + 1.0))
    c = math.exp(2.0 * k)
    for j in range(out.shape[0]):
        out[j] = g
        g *= r
        r *= c


@numba.njit(cache=True, nogil=True, inline="always")
def _add_row(E, slot, W8, y, x_first, values, count, width, scale):  # noqa: ANN001
    """E += scale * values[j] at pixel (x_first + j, y), j < count, within the image; block
    by block (one slot look-up per 8 pixels)."""
    row = (y // B) * W8
    inner = (y % B) * B
    x = max(x_first, 0)
    end = min(x_first + count, width)
    while x < end:
        bx = x // B
        stop = min((bx + 1) * B, end)
        at = slot[row + bx] + inner - bx * B
        for xx in range(x, stop):
            E[at + xx] += scale * values[xx - x_first]
        x = stop


@numba.njit(cache=True, nogil=True)
def sensor_blocks(
    signal: np.ndarray,
    noise: np.ndarray,
    blocks: np.ndarray,
    rows: np.ndarray,
    pre: np.ndarray,
    W8: int,
    cols: int,
    mosaic: np.ndarray,
) -> None:
    """The sensor's grey levels of the touched blocks, tiled into ``mosaic`` (block i at tile
    row i // cols, column i % cols): the background before JPEG (bank frame ``rows[band]`` of
    ``pre``) plus ``signal`` (nb * 64,) float32, the response to the LEDs' exposure, plus its
    shot noise ``noise`` (nb * 64,) float32 (empty: none), clipped and rounded to uint8."""
    zero = np.float32(0.0)
    full = np.float32(255.0)
    half = np.float32(0.5)
    shot = noise.shape[0] > 0
    for i in range(blocks.shape[0]):
        by = blocks[i] // W8
        bx = blocks[i] % W8
        src = pre[rows[by]]
        ty = (i // cols) * B
        tx = (i % cols) * B
        q = i * B * B
        for y in range(B):
            for x in range(B):
                val = np.float32(src[by * B + y, bx * B + x]) + signal[q]
                if shot:
                    val += noise[q]
                mosaic[ty + y, tx + x] = np.uint8(min(max(val, zero), full) + half)
                q += 1


@numba.njit(cache=True, nogil=True)
def place_blocks(mosaic: np.ndarray, blocks: np.ndarray, W8: int, cols: int, out: np.ndarray):
    """out (H, W) uint8 <- the blocks of ``mosaic`` (tiled as in :func:`sensor_blocks`), cropped
    to the frame."""
    H, W = out.shape
    for i in range(blocks.shape[0]):
        y0 = (blocks[i] // W8) * B
        x0 = (blocks[i] % W8) * B
        ty = (i // cols) * B
        tx = (i % cols) * B
        ny = min(B, H - y0)
        nx = min(B, W - x0)
        if ny == B and nx == B:
            for y in range(B):
                for x in range(B):
                    out[y0 + y, x0 + x] = mosaic[ty + y, tx + x]
        else:
            for y in range(ny):
                for x in range(nx):
                    out[y0 + y, x0 + x] = mosaic[ty + y, tx + x]


@numba.njit(cache=True, nogil=True)
def copy_bands(bands: np.ndarray, rows: np.ndarray, changed: np.ndarray, H8: int, view):  # noqa: ANN001
    """view (full, B * W) uint8 <- the 8-row bands ``b`` with ``changed[b]``: band b of bank
    frame ``rows[b]`` (``bands`` (k * H8, B * W), bank frame r's band b at row r * H8 + b).
    One call, the GIL released: the copies of a frame's bands do not queue for it one by one
    behind the other threads."""
    for b in range(view.shape[0]):
        if changed[b]:
            src = bands[rows[b] * H8 + b]
            dst = view[b]
            for j in range(dst.shape[0]):
                dst[j] = src[j]


@numba.njit(cache=True, nogil=True)
def restore_blocks(post: np.ndarray, rows: np.ndarray, blocks: np.ndarray, W8: int, out):  # noqa: ANN001
    """out (H, W) uint8 <- the background of the listed blocks: block b from bank frame
    ``rows[b // W8]`` of ``post`` (k, Hp, W), cropped to the frame."""
    H, W = out.shape
    for i in range(blocks.shape[0]):
        by = blocks[i] // W8
        y0 = by * B
        x0 = (blocks[i] % W8) * B
        r = rows[by]
        ny = min(B, H - y0)
        nx = min(B, W - x0)
        if ny == B and nx == B:
            for y in range(y0, y0 + B):
                for x in range(x0, x0 + B):
                    out[y, x] = post[r, y, x]
        else:
            for y in range(y0, y0 + ny):
                for x in range(x0, x0 + nx):
                    out[y, x] = post[r, y, x]

"""The blinking ID code of the C LED (docs/architecture.md section 5): validation and a
codebook generator.

A codeword is a string of ``L`` characters ``'0'``/``'1'`` (``'1'`` = C LED on), played cyclically
with an arbitrary phase. A codebook is valid when

1. every codeword is binary and all have the same length ``L >= 1``;
2. no codeword equals a non-trivial rotation of itself (it is *aperiodic*; otherwise the phase, and
   with it the word boundary, is ambiguous);
3. no codeword has more than :data:`MAX_ZERO_RUN` zeros in a row, counted cyclically (the tracker
   sees the C LED at least every ``MAX_ZERO_RUN + 1`` bits, so it can always tell front from back);
4. every rotation of one codeword is at Hamming distance >= :data:`MIN_DISTANCE` from every
   rotation of every other (:func:`cyclic_distance`): a window of ``L`` bits with one wrong bit is
   still nearest to the right robot's code (or, not correcting, up to two wrong bits are detected).

:func:`generate_codebook` picks codewords greedily (a "lexicode") from the aperiodic necklaces of
length ``L`` that satisfy rule 3, visiting them in a fixed order, so the result is deterministic and
the codebook for ``n`` robots is a prefix of the one for ``n + 1`` of the same length. The length
grows until the fleet fits. Capacity (greedy codebook size) per length, see :data:`CAPACITY`:

    L:        6  7  8  9  10  11  12  13  14  15  16   17   18   19   20
    capacity: 2  2  3  4   5   9  12  20  32  49  84  145  233  416  700

(regenerate with ``python -c "import tracker.ledcode as c; print(c.capacity(20))"``), so 10 robots
get 12-bit codes, 100 robots 17-bit codes; at 1/15 s per bit a 17-bit word plays in ~1.1 s.
(Lengths 1-5 hold one word each.) Generating the 17-bit book takes ~15 ms.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache

import numpy as np

MIN_DISTANCE = 3  # minimum cyclic Hamming distance between different codewords
MAX_ZERO_RUN = 3  # maximum number of consecutive zeros, cyclically
MAX_LENGTH = 22  # longest code the generator builds (2^22 words of bookkeeping, ~30 MB)

# Greedy codebook size for each length (see the module docstring); filled lazily by capacity().
CAPACITY: dict[int, int] = {}


class CodeError(ValueError):
    """A codeword or codebook breaks a rule of docs/architecture.md section 5; the message names
    the code(s) and rule."""


def _bits(code: str) -> np.ndarray:
    if not isinstance(code, str) or not code or set(code) - {"0", "1"}:
        raise CodeError(f"code {code!r}: must be a non-empty string of '0' and '1'")
    return np.frombuffer(code.encode("ascii"), dtype=np.uint8) - ord("0")


def _rotations(bits: np.ndarray) -> np.ndarray:
    """(L, L) uint8: row k is ``bits`` rotated left by k (row k, column j = bits[(j + k) % L])."""
    L = bits.shape[-1]
    idx = (np.arange(L)[:, None] + np.arange(L)[None, :]) % L
    return bits[idx]


def cyclic_distance(a: str, b: str) -> int:
    """Minimum Hamming distance between ``a`` and every cyclic rotation of ``b`` (same length).

    Symmetric, and invariant under rotating either argument.
    """
    ba, bb = _bits(a), _bits(b)
    if ba.shape != bb.shape:
        raise CodeError(f"codes {a!r} and {b!r}: different lengths {ba.size} and {bb.size}")
    return int(np.min(np.sum(_rotations(bb) != ba[None, :], axis=1)))


def max_zero_run(code: str) -> int:
    """Longest run of '0' in ``code`` read cyclically (``len(code)`` for the all-zero word)."""
    if "1" not in code:
        return len(code)
    doubled = code + code
    return max(len(run) for run in doubled.split("1"))


def period(code: str) -> int:
    """Smallest p > 0 with code == code rotated by p (``len(code)`` when aperiodic)."""
    L = len(code)
    return next(p for p in range(1, L + 1) if L % p == 0 and code[p:] + code[:p] == code)


def check_codeword(code: str) -> None:
    """Rules 1-3 for one codeword; raises CodeError naming it and the rule."""
    _bits(code)
    if max_zero_run(code) > MAX_ZERO_RUN:
        raise CodeError(
            f"code {code!r}: {max_zero_run(code)} zeros in a row (cyclically), "
            f"at most {MAX_ZERO_RUN} allowed"
        )
    p = period(code)
    if p < len(code):
        raise CodeError(
            f"code {code!r}: periodic (equals itself rotated by {p} bits), the phase would be "
            "ambiguous; codewords must be aperiodic"
        )


def validate_codebook(codes: Sequence[str]) -> None:
    """Check every rule of docs/architecture.md section 5 (module docstring); raise CodeError
    naming the offenders.

    Vectorised: ``n`` codes of length ``L`` cost one (n, n, L) comparison per rotation.
    """
    codes = list(codes)
    if not codes:
        raise CodeError("codebook is empty")
    for code in codes:
        _bits(code)
    lengths = sorted({len(c) for c in codes})
    if len(lengths) > 1:
        first = {n: next(c for c in codes if len(c) == n) for n in lengths}
        raise CodeError(
            "codes must all have the same length, got lengths "
            + ", ".join(f"{n} (e.g. {first[n]!r})" for n in lengths)
        )
    seen: dict[str, int] = {}
    for i, code in enumerate(codes):
        if code in seen:
            raise CodeError(f"code {code!r}: duplicate (entries {seen[code]} and {i})")
        seen[code] = i
        check_codeword(code)
    arr = codes_as_arrays(codes).astype(bool)
    n, L = arr.shape
    rot = np.stack([np.roll(arr, -k, axis=1) for k in range(L)], axis=1)  # (n, L, L)
    # dist[i, j] = min over k of Hamming(arr[i], rot[j, k])
    dist = np.full((n, n), L, dtype=np.int64)
    for k in range(L):
        d = np.count_nonzero(arr[:, None, :] != rot[None, :, k, :], axis=2)
        np.minimum(dist, d, out=dist)
    np.fill_diagonal(dist, MIN_DISTANCE)  # a code is not compared with itself
    bad = np.argwhere(dist < MIN_DISTANCE)
    if bad.size:
        i, j = (int(v) for v in bad[0])
        raise CodeError(
            f"codes {codes[i]!r} and {codes[j]!r}: cyclic Hamming distance {int(dist[i, j])}, "
            f"must be >= {MIN_DISTANCE} between all rotations of different codes"
            + (f" ({len(bad) // 2} such pairs)" if len(bad) > 2 else "")
        )


def codes_as_arrays(codes: Sequence[str]) -> np.ndarray:
    """(n, L) uint8 bit matrix of equal-length codewords, row i = codes[i], 1 = LED on."""
    codes = list(codes)
    if not codes:
        raise CodeError("codebook is empty")
    rows = [_bits(c) for c in codes]
    if len({r.size for r in rows}) > 1:
        raise CodeError(f"codes must all have the same length, got {[r.size for r in rows]}")
    return np.stack(rows).astype(np.uint8)


def _as_int(bits: np.ndarray) -> int:
    return int("".join(map(str, bits.tolist())), 2)


@cache
def _greedy(length: int) -> tuple[str, ...]:
    """The full greedy codebook of one length (every admissible word visited once)."""
    L = length
    size = 1 << L
    words = np.arange(size, dtype=np.int32 if L < 31 else np.int64)
    mask = size - 1
    top = MAX_ZERO_RUN + 1
    # Stream over the rotations (rotate left by k bits within L bits) instead of storing an
    # (L, 2^L) table: the canonical (smallest) rotation marks one word per necklace, a rotation
    # equal to the word marks it periodic, a rotation starting with `top` zeros a long zero run.
    is_necklace = np.ones(size, dtype=bool)
    aperiodic = np.ones(size, dtype=bool)
    short_runs = words != 0 if L <= MAX_ZERO_RUN else np.ones(size, dtype=bool)
    for k in range(L):
        rot = ((words << k) | (words >> (L - k))) & mask if k else words
        if k:
            is_necklace &= words <= rot
            aperiodic &= rot != words
        if L > MAX_ZERO_RUN:
            short_runs &= (rot >> (L - top)) != 0
    candidates = words[is_necklace & aperiodic & short_runs]
    # Visit order: most ones first (the C LED lit more often is easier to see and to decode),
    # then by value. Fixed, so the codebook is deterministic.
    ones = np.array([bin(int(c)).count("1") for c in candidates])
    order = np.lexsort((candidates, -ones))
    candidates = candidates[order]
    # Ball of radius MIN_DISTANCE - 1 around 0: the XOR patterns of weight < MIN_DISTANCE.
    single = 1 << np.arange(L, dtype=np.int64)
    patterns = [np.zeros(1, dtype=np.int64), single]
    if MIN_DISTANCE - 1 >= 2:
        i, j = np.triu_indices(L, k=1)
        patterns.append(single[i] | single[j])
    assert MIN_DISTANCE == 3, "the ball below covers radius 2"
    ball = np.concatenate(patterns)
    covered = np.zeros(size, dtype=bool)  # words within distance < 3 of a chosen rotation
    chosen: list[str] = []
    for c in candidates:
        if covered[c]:
            continue
        chosen.append(format(int(c), f"0{L}b"))
        c = int(c)
        rots = np.array([((c << k) | (c >> (L - k))) & mask for k in range(L)], dtype=np.int64)
        covered[(rots[:, None] ^ ball[None, :]).ravel()] = True
    return tuple(chosen)


def capacity(max_length: int = 18) -> dict[int, int]:
    """Greedy codebook size for each length 1..max_length (cached in :data:`CAPACITY`)."""
    for L in range(1, max_length + 1):
        if L not in CAPACITY:
            CAPACITY[L] = len(_greedy(L))
    return {L: CAPACITY[L] for L in range(1, max_length + 1)}


def generate_codebook(n: int, *, length: int | None = None) -> list[str]:
    """``n`` codewords meeting docs/architecture.md section 5, of the shortest length that fits
    (or of ``length``).

    Deterministic. Raises CodeError when ``length`` is given and too short for ``n`` codes, or
    when ``n`` would need more than :data:`MAX_LENGTH` bits.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise CodeError(f"number of codes must be an integer >= 1, got {n!r}")
    if length is not None:
        if isinstance(length, bool) or not isinstance(length, int) or length < 1:
            raise CodeError(f"code length must be an integer >= 1, got {length!r}")
        if length > MAX_LENGTH:
            raise CodeError(f"code length {length} exceeds the generator's limit {MAX_LENGTH}")
        book = _greedy(length)
        if len(book) < n:
            raise CodeError(
                f"{n} codes do not fit in {length} bits (capacity {len(book)}); "
                "use a longer length or leave it out"
            )
        return list(book[:n])
    for L in range(1, MAX_LENGTH + 1):
        book = _greedy(L)
        CAPACITY[L] = len(book)
        if len(book) >= n:
            return list(book[:n])
    raise CodeError(f"{n} codes need more than {MAX_LENGTH} bits")

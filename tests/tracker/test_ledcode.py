import numpy as np
import pytest

from tracker.ledcode import (
    CodeError,
    capacity,
    codes_as_arrays,
    cyclic_distance,
    generate_codebook,
    max_zero_run,
    period,
    validate_codebook,
)


def _rotations(code: str) -> list[str]:
    return [code[k:] + code[:k] for k in range(len(code))]


def _brute_distance(a: str, b: str) -> int:
    return min(sum(x != y for x, y in zip(a, r, strict=True)) for r in _rotations(b))


def test_cyclic_distance_small_cases():
    assert cyclic_distance("0111", "1110") == 0  # a rotation
    assert cyclic_distance("0111", "0011") == 1
    assert cyclic_distance("000111", "010101") == 2
    assert cyclic_distance("110100", "110100") == 0
    rng = np.random.default_rng(3)
    for _ in range(200):
        L = int(rng.integers(3, 14))
        a = "".join(rng.choice(["0", "1"], L))
        b = "".join(rng.choice(["0", "1"], L))
        d = cyclic_distance(a, b)
        assert d == _brute_distance(a, b)
        assert d == cyclic_distance(b, a)  # symmetric
        assert d == cyclic_distance(a[2:] + a[:2], b)  # rotation invariant
    with pytest.raises(CodeError, match="different lengths"):
        cyclic_distance("0111", "01111")


def test_generated_codebooks_meet_every_rule_for_1_to_120_robots():
    lengths = {}
    for n in range(1, 121):
        codes = generate_codebook(n)
        assert len(codes) == n
        validate_codebook(codes)  # the validator's own checks
        L = len(codes[0])
        lengths[n] = L
        # independent brute-force checks of docs/architecture.md section 5 on a sample of pairs
        for c in codes:
            assert len(c) == L
            assert max_zero_run(c) <= 3, c
            assert all(r != c for r in _rotations(c)[1:]), f"{c} periodic"
        if n in (10, 50, 120):
            for i in range(n):
                for j in range(i + 1, n):
                    assert _brute_distance(codes[i], codes[j]) >= 3, (codes[i], codes[j])
    # the length grows with the fleet, never shrinks, and is the shortest that fits
    assert [lengths[n] for n in (1, 2, 3, 4, 5, 9, 10, 12, 13, 20, 21, 100, 120)] == [
        1, 6, 8, 9, 10, 11, 12, 12, 13, 13, 14, 17, 17,
    ]  # fmt: skip
    assert all(lengths[n] <= lengths[n + 1] for n in range(1, 120))
    cap = capacity(17)
    for n in range(2, 121):
        assert cap[lengths[n] - 1] < n <= cap[lengths[n]]


def test_codebook_is_deterministic_prefix_and_fast():
    big = generate_codebook(100)  # its speed is `swarmstage bench`'s
    assert big == generate_codebook(100)
    assert generate_codebook(60, length=17) == big[:60]
    assert len(generate_codebook(300)[0]) == 19


def test_fixed_length_and_bad_requests():
    codes = generate_codebook(5, length=14)
    assert {len(c) for c in codes} == {14}
    validate_codebook(codes)
    with pytest.raises(CodeError, match="do not fit in 10 bits"):
        generate_codebook(50, length=10)
    with pytest.raises(CodeError, match=">= 1"):
        generate_codebook(0)


@pytest.mark.parametrize(
    ("codes", "message", "offenders"),
    [
        (["0111011", "0102111"], "must be a non-empty string of '0' and '1'", ["0102111"]),
        ([], "codebook is empty", []),
        (["011111", "0111111"], "same length, got lengths 6", ["011111", "0111111"]),
        (["01111111", "01111111"], "duplicate (entries 0 and 1)", ["01111111"]),
        (["01010101"], "periodic (equals itself rotated by 2 bits)", ["01010101"]),
        (["00001111"], "4 zeros in a row (cyclically), at most 3 allowed", ["00001111"]),
        (["00111100"], "4 zeros in a row", ["00111100"]),  # the run wraps around the end
        (["011111111", "101111111"], "cyclic Hamming distance 0", ["011111111", "101111111"]),
        (["011111111", "001111111"], "cyclic Hamming distance 1", ["011111111", "001111111"]),
        (["0111111111", "0011011111"], "cyclic Hamming distance 2", ["0111111111", "0011011111"]),
    ],
)
def test_validate_rejects_each_rule(codes, message, offenders):
    with pytest.raises(CodeError) as e:
        validate_codebook(codes)
    assert message in str(e.value)
    for c in offenders:  # names the offending code(s)
        assert repr(c) in str(e.value)


def test_validate_names_both_codes_of_a_close_pair():
    good = generate_codebook(12)
    bad = [*good, good[3][1:] + ("1" if good[3][0] == "0" else "0")]  # rotation + 1 bit flip
    with pytest.raises(CodeError) as e:
        validate_codebook(bad)
    msg = str(e.value)
    assert repr(bad[-1]) in msg and "must be >= 3" in msg


def test_codes_as_arrays_and_helpers():
    arr = codes_as_arrays(["0111", "1011"])
    assert arr.dtype == np.uint8 and arr.shape == (2, 4)
    assert arr.tolist() == [[0, 1, 1, 1], [1, 0, 1, 1]]
    assert period("010101") == 2 and period("011011011") == 3 and period("0111") == 4
    assert max_zero_run("0001000") == 6 and max_zero_run("0000") == 4 and max_zero_run("11") == 0

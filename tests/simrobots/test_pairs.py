"""simrobots.pairs.close_pairs: the same pairs as scipy's k-d tree, every spread and reach."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from simrobots.pairs import close_pairs


def as_set(pairs: np.ndarray) -> set[tuple[int, int]]:
    return {(int(a), int(b)) for a, b in pairs}


@pytest.mark.parametrize(
    ("n", "spread", "reach"),
    [(2, 0.05, 0.1), (300, 0.5, 0.13), (3000, 15.0, 0.13), (3000, 15.0, 2.0), (500, 1e4, 0.2)],
)
def test_the_pairs_are_the_k_d_trees(n: int, spread: float, reach: float) -> None:
    rng = np.random.default_rng(n)
    xy = rng.uniform(-spread / 2, spread / 2, (n, 2))
    got = close_pairs(xy, reach)
    want = cKDTree(xy).query_pairs(reach, output_type="ndarray")
    assert got.shape == (want.shape[0], 2)
    assert np.all(got[:, 0] < got[:, 1])
    assert as_set(got) == as_set(want)


def test_a_dense_crowd_overflows_the_first_guess_and_still_lists_every_pair() -> None:
    # 400 points within 1 cm, reach 1 m: all 79,800 pairs, far above the 8 n + 64 first guess
    xy = np.random.default_rng(1).uniform(0, 0.01, (400, 2))
    assert close_pairs(xy, 1.0).shape[0] == 400 * 399 // 2


def test_non_finite_points_are_in_no_pair_and_the_rest_are_kept() -> None:
    xy = np.array([[0.0, 0.0], [np.nan, 0.0], [0.05, 0.0], [np.inf, np.inf], [0.3, 0.0]])
    assert as_set(close_pairs(xy, 0.1)) == {(0, 2)}
    assert close_pairs(xy[:1], 0.1).shape == (0, 2)
    assert close_pairs(xy[[1, 3]], 0.1).shape == (0, 2)

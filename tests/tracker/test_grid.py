"""The compiled grid search (tracker.grid) and the R/F pair search on it, against brute force."""

from __future__ import annotations

import numpy as np

from tracker.grid import nearest_within
from tracker.tracks import TrackConfig, _c_and_f, find_pairs


def brute_nearest(points: np.ndarray, query: np.ndarray, tol: float) -> np.ndarray:
    with np.errstate(over="ignore", invalid="ignore"):
        d = np.linalg.norm(query[:, None] - points[None], axis=2)
    d = np.where(np.isnan(d), np.inf, d)
    j = np.argmin(d, axis=1)
    return np.where(d[np.arange(len(query)), j] <= tol, j, -1)


def test_nearest_within_matches_brute_force_with_outliers_and_nan():
    rng = np.random.default_rng(4)
    points = rng.uniform(-0.75, 0.75, (400, 2))
    points[:3] = [[50.0, -80.0], [np.nan, 0.1], [0.2, np.inf]]  # far off, not finite
    query = np.concatenate([points[3:200] + rng.normal(0, 0.001, (197, 2)),
                            rng.uniform(-0.8, 0.8, (300, 2)), [[50.0005, -80.0]],
                            [[np.nan, np.nan]], [[1e300, -1e300]]])  # fmt: skip
    got = nearest_within(points, query, 0.0015)
    np.testing.assert_array_equal(got, brute_nearest(points, query, 0.0015))
    assert got[-3] == 0 and got[-2] == -1 and got[-1] == -1
    assert (got[:197] >= 0).mean() > 0.5
    assert nearest_within(np.zeros((0, 2)), query, 0.01).tolist() == [-1] * len(query)


def test_pairs_are_every_blob_pair_at_the_led_spacing_and_c_is_the_nearest_blob():
    rng = np.random.default_rng(5)
    cfg = TrackConfig()
    # robots on a grid 0.1 m apart, random headings, C lit on half of them, and clutter
    centres = np.stack(np.meshgrid(np.arange(-0.6, 0.61, 0.1), np.arange(-0.6, 0.61, 0.1)), -1)
    centres = centres.reshape(-1, 2)
    th = rng.uniform(-np.pi, np.pi, len(centres))
    fwd = np.stack([np.cos(th), np.sin(th)], 1)
    left = np.stack([-fwd[:, 1], fwd[:, 0]], 1)
    r, f = centres - 0.018 * fwd, centres + 0.018 * fwd
    c = (r + 0.015 * left)[::2]
    clutter = rng.uniform(-0.7, 0.7, (60, 2))
    xy = np.concatenate([r, f, c, clutter]) + rng.normal(0, 0.0003, (len(r) * 2 + len(c) + 60, 2))
    pairs = find_pairs(xy, cfg)
    d = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    i, j = np.nonzero(np.triu(np.abs(d - cfg.led_spacing) <= cfg.spacing_tolerance, k=1))
    every = np.stack([i, j], 1)
    # all of them, sorted, but those that are a robot's C and F (a blob where its R would be:
    # tracker.tracks._c_and_f, issue 17; here clutter now and then)
    # (only pairs without a C beside them: a pair with C is R/F)
    fc = _c_and_f(xy, every, cfg)
    kept = {tuple(e) for e in pairs.ends.tolist()}
    dropped = [tuple(e) for e in every.tolist() if tuple(e) not in kept]
    assert set(dropped) <= {tuple(e) for e in every[fc].tolist()}
    assert len(dropped) <= 12 and kept <= {tuple(e) for e in every.tolist()}
    robot = {(k, k + len(r)) for k in range(0, len(r), 2)}  # the robots with C lit
    assert robot <= kept  # never a robot's R/F pair with its C beside it
    assert len(pairs) >= len(centres)
    a, b = xy[pairs.ends[:, 0]], xy[pairs.ends[:, 1]]
    np.testing.assert_allclose(pairs.mid, 0.5 * (a + b))
    u = (b - a) / np.linalg.norm(b - a, axis=1)[:, None]
    lft = np.stack([-u[:, 1], u[:, 0]], 1)
    for place, got in ((a + cfg.c_offset * lft, pairs.c_a), (b - cfg.c_offset * lft, pairs.c_b)):
        np.testing.assert_array_equal(got, brute_nearest(xy, place, cfg.c_tolerance))
    # every robot with C lit is a pair with C on the R side
    assert (pairs.c_side != 0).sum() >= len(c)

"""Timing helpers for the benchmark: medians of repeated wall-clock measurements."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np


def median_ms(fn: Callable[[], Any], *, repeat: int, warmup: int = 1) -> dict[str, float]:
    """Run ``fn`` ``warmup`` + ``repeat`` times; median, p10 and p90 of the timed runs in ms
    (wall clock), and the median CPU time of this process per run, ms (``cpu_median_ms``: on a
    shared machine the wall clock also counts the time other jobs held the core)."""
    for _ in range(warmup):
        fn()
    samples = np.empty(repeat)
    cpu = np.empty(repeat)
    for k in range(repeat):
        c0 = time.process_time()
        t0 = time.perf_counter()
        fn()
        samples[k] = (time.perf_counter() - t0) * 1e3
        cpu[k] = (time.process_time() - c0) * 1e3
    return {
        "median_ms": float(np.median(samples)),
        "p10_ms": float(np.percentile(samples, 10)),
        "p90_ms": float(np.percentile(samples, 90)),
        "cpu_median_ms": float(np.median(cpu)),
        "repeat": repeat,
    }

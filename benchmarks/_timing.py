"""The benchmarks' timer: the median of a few runs after a warm-up (machines are shared and noisy)."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any


def median_time(fn: Callable[[], Any], repeats: int = 5) -> tuple[float, Any]:
    """(median seconds of ``repeats`` calls after one warm-up call, the last call's result)."""
    out = fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), out


def median_times(fns: list[Callable[[], Any]], repeats: int = 5) -> list[float]:
    """Median seconds of each of ``fns``, called in turn ``repeats`` times after one warm-up call
    each: the rows of a ratio share the same minutes of a machine whose speed drifts."""
    for fn in fns:
        fn()
    ts: list[list[float]] = [[] for _ in fns]
    for _ in range(repeats):
        for fn, row in zip(fns, ts, strict=True):
            t = time.perf_counter()
            fn()
            row.append(time.perf_counter() - t)
    return [statistics.median(row) for row in ts]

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

"""Shared by the benchmarks: the median wall time of a call, after one warm-up call."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any


def median_time(repeats: int, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> tuple[float, Any]:
    fn(*args, **kwargs)  # warm-up: caches and first-call costs are not the figure
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn(*args, **kwargs)
        times.append(time.perf_counter() - start)
    return statistics.median(times), result

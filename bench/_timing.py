"""Shared by the benchmarks: the median wall time of a call (after one warm-up call), the machine's name."""

from __future__ import annotations

import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any


def median_time(repeats: int, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> tuple[float, Any]:
    fn(*args, **kwargs)  # warm-up: caches and first-call costs are not the figure
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn(*args, **kwargs)
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def wait_for_health(client: Any, tries: int = 200) -> None:
    """Until a just-started `rig-daq serve` answers GET /health (20 s at most)."""
    import httpx

    for _ in range(tries):
        try:
            client.get("/health")
            return
        except httpx.HTTPError:
            time.sleep(0.1)
    raise RuntimeError("rig-daq serve did not answer within 20 s")


def until(page: Any, expression: str, timeout_s: float = 60.0) -> None:
    """Until ``expression`` is true in the Playwright ``page``, polled from here: the dashboard's CSP
    refuses the eval that Playwright's own wait_for_function needs."""
    deadline = time.monotonic() + timeout_s
    while not page.evaluate(expression):
        if time.monotonic() > deadline:
            raise TimeoutError(f"not within {timeout_s:g} s: {expression}")
        page.wait_for_timeout(10)


def percentile(values: list[float], q: float) -> float:
    """The nearest-rank ``q``-th percentile (q in 0…100): with 20 values, p99 is the largest."""
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, round(q / 100 * (len(ordered) - 1))))]


def machine() -> str:
    """The CPU model and core count (benchmark figures differ about 2× between machines of one kind)."""
    try:
        model = next(line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                     if line.startswith("model name"))
    except (OSError, StopIteration):
        model = platform.processor() or platform.machine()
    return f"{model}, {os.cpu_count()} cores"

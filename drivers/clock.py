"""The one clock: every time-dependent piece takes one, never time.time() directly (docs/design-notes.md)."""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    """Seconds on a monotonic scale, and a way to let time pass."""

    def now(self) -> float: ...

    def sleep(self, dt_s: float) -> None: ...


class RealClock:
    """Wall time in the lab: monotonic seconds, real sleeps."""

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, dt_s: float) -> None:
        if dt_s > 0:
            time.sleep(dt_s)


REAL_CLOCK = RealClock()

"""Monitors: one small base with a hold time, and the kinds the rig needs.

In the shape of Bluesky's ``suspenders.py`` (one base, a few kinds, a message in words), but a
trip here stops the test instead of pausing it. A monitor is fed ``update(t, value)`` on the test
clock; its condition must hold for ``hold_s`` before it trips, so a shorter glitch never does,
and a good value resets it. Each names what it watches and says why it tripped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Trip:
    monitor: str
    reason: str
    kind: str          # "limit" (a test limit reached) or "fault" (equipment or data)


def _finite(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def beyond(value: float, limit: float) -> str:
    """``value`` with enough decimals to be seen on the far side of ``limit`` (80.04 → "80.04", not "80.0")."""
    for digits in range(1, 7):
        text = f"{value:.{digits}f}"
        if float(text) != limit and (float(text) > limit) == (value > limit):
            return text
    return repr(value)


def seconds(s: float) -> str:
    return f"{s:.0f} s" if s >= 10 else f"{s:.1f} s"


# On a real clock ten 10 Hz ticks span 1 s give or take their jitter: a hold is met that close to
# its length, or a 1 s hold would wait an eleventh tick about half the time (bench/reaction.py)
HOLD_TOLERANCE_S = 0.01


class Monitor:
    """Trips when ``problem`` has named something wrong for at least ``hold_s`` of test time."""

    def __init__(self, name: str, hold_s: float = 0.0, kind: str = "fault") -> None:
        if hold_s < 0:
            raise ValueError(f"{name}: hold time must be >= 0 s, got {hold_s}")
        self.name, self.hold_s, self.kind = name, hold_s, kind
        self.since: float | None = None

    def problem(self, t: float, value: Any) -> str | None:
        """What is wrong with ``value`` in words, or None when it is fine."""
        raise NotImplementedError

    def update(self, t: float, value: Any) -> Trip | None:
        why = self.problem(t, value)
        if why is None:
            self.since = None
            return None
        if self.since is None:
            self.since = t
        held = t - self.since
        if held >= self.hold_s - HOLD_TOLERANCE_S:
            return Trip(self.name, why + (f" (for {seconds(held)})" if self.hold_s > 0 else ""), self.kind)
        return None

    def reset(self) -> None:
        self.since = None

    def describe(self) -> str:
        return self.name


class Above(Monitor):
    """A value above a limit (``below=True``: under a floor). None or NaN is no reading, not a trip."""

    def __init__(self, name: str, limit: float, unit: str, hold_s: float = 0.0, kind: str = "limit",
                 below: bool = False, what: str = "limit", rule: str | None = None) -> None:
        super().__init__(name, hold_s, kind)
        self.limit, self.unit, self.below, self.what, self.rule = limit, unit, below, what, rule

    def problem(self, t: float, value: Any) -> str | None:
        if not _finite(value) or (value >= self.limit if self.below else value <= self.limit):
            return None
        side = "below" if self.below else "above"
        return f"{self.name} {beyond(value, self.limit)} {self.unit} {side} the {self.limit:g} {self.unit} {self.what}"

    def describe(self) -> str:
        return self.rule or f"{self.name} {'<' if self.below else '>'} {self.limit:g} {self.unit}"


class Deviation(Monitor):
    """A value further than ``tolerance`` from its setpoint."""

    def __init__(self, name: str, setpoint: float, tolerance: float, unit: str, hold_s: float = 0.0) -> None:
        super().__init__(name, hold_s)
        self.setpoint, self.tolerance, self.unit = setpoint, tolerance, unit

    def problem(self, t: float, value: Any) -> str | None:
        if not _finite(value) or abs(value - self.setpoint) <= self.tolerance:
            return None
        off = value - self.setpoint
        return (f"{self.name} {value:.0f} {self.unit}, {abs(off):.0f} {self.unit} {'above' if off > 0 else 'below'} "
                f"the {self.setpoint:g} {self.unit} setpoint (tolerance ± {self.tolerance:g} {self.unit})")

    def describe(self) -> str:
        return f"{self.name} off {self.setpoint:g} ± {self.tolerance:g} {self.unit}"


class Frozen(Monitor):
    """A value that has not moved by more than ``band`` for ``hold_s`` (a stopped counter, a stuck reading)."""

    def __init__(self, name: str, hold_s: float, band: float = 0.0, meaning: str = "") -> None:
        super().__init__(name, hold_s)
        self.band, self.meaning = band, meaning
        self._anchor: float | None = None

    def update(self, t: float, value: Any) -> Trip | None:
        if not _finite(value):
            return None
        if self._anchor is None or abs(value - self._anchor) > self.band:
            self._anchor, self.since = value, t
            return None
        held = t - (self.since if self.since is not None else t)
        if held >= self.hold_s - 1e-9:
            meaning = f": {self.meaning}" if self.meaning else ""
            return Trip(self.name, f"{self.name} unchanged at {value:g} for {seconds(held)}{meaning}", self.kind)
        return None

    def reset(self) -> None:
        self.since = self._anchor = None

    def describe(self) -> str:
        return f"{self.name} unchanged for {self.hold_s:g} s"


class Alarm(Monitor):
    """An alarm bit that is set (``value`` truthy) for ``hold_s``; ``meaning`` says what it means."""

    def __init__(self, name: str, meaning: str, hold_s: float = 0.0) -> None:
        super().__init__(name, hold_s)
        self.meaning = meaning

    def problem(self, t: float, value: Any) -> str | None:
        return f"{self.name}: {self.meaning}" if value else None

    def describe(self) -> str:
        return f"{self.name} set" + (f" for {self.hold_s:g} s" if self.hold_s else "")


class Condition(Monitor):
    """A source's own verdict: ``value`` is None when fine, else the words of what is wrong."""

    def __init__(self, name: str, hold_s: float = 0.0, rule: str | None = None) -> None:
        super().__init__(name, hold_s)
        self.rule = rule

    def problem(self, t: float, value: Any) -> str | None:
        return None if value is None else f"{self.name}: {value}"

    def describe(self) -> str:
        return (self.rule or f"{self.name} faulty") + (f" for {self.hold_s:g} s" if self.hold_s else "")


class Silent(Monitor):
    """A source that has delivered nothing for more than ``hold_s``: ``value`` is the time it last did."""

    def __init__(self, name: str, hold_s: float, what: str = "nothing received", word: str = "silent") -> None:
        super().__init__(name, hold_s)
        self.what, self.word = what, word

    def update(self, t: float, value: Any) -> Trip | None:
        if not _finite(value):
            return None
        silent = t - value
        if silent > self.hold_s + 1e-9:
            return Trip(self.name, f"{self.name} {self.word} for {seconds(silent)} ({self.what})", self.kind)
        return None

    def describe(self) -> str:
        return f"{self.name} {self.word} > {self.hold_s:g} s"

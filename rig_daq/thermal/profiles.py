"""Braking-power profiles on a time grid (W per point, held over the interval that follows)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .network import as_time_grid


def constant(t_s: object, power_w: float) -> np.ndarray:
    return np.full(as_time_grid(t_s).size, float(power_w))


def linear_drift(t_s: object, start_w: float, end_w: float, duration_s: float | None = None) -> np.ndarray:
    """From ``start_w`` at t_s[0] to ``end_w`` after ``duration_s`` (default: the grid's span).

    spec §2: under a constant driving-power setpoint the braking power drifts upward, about
    linearly, as the free-roll losses fall.
    """
    t = as_time_grid(t_s)
    span = (t[-1] - t[0]) if duration_s is None else duration_s
    if span <= 0:
        return np.full(t.size, float(start_w))
    return start_w + (end_w - start_w) * (t - t[0]) / span


def steps(t_s: object, changes: Sequence[tuple[float, float]], initial_w: float = 0.0) -> np.ndarray:
    """Piecewise constant: ``changes`` are (time s, power W) from which each level holds."""
    t = as_time_grid(t_s)
    p = np.full(t.size, float(initial_w))
    for at_s, power_w in sorted(changes):
        p[t >= at_s] = power_w
    return p


def on_off(t_s: object, power_w: float, on_s: float, off_s: float, start_s: float | None = None) -> np.ndarray:
    """Braking cycles: ``power_w`` for ``on_s``, then none for ``off_s``, repeated."""
    if on_s <= 0 or off_s < 0:
        raise ValueError("on_s must be > 0 and off_s >= 0")
    t = as_time_grid(t_s)
    phase = np.mod(t - (t[0] if start_s is None else start_s), on_s + off_s)
    return np.where((phase < on_s) & (t >= (t[0] if start_s is None else start_s)), float(power_w), 0.0)

"""Test time as a technician reads it: h:mm:ss in text, h:mm on axes with ticks on whole hours (or
round minutes on a short run)."""

from __future__ import annotations

from typing import Any

STEPS_S = (60, 120, 300, 600, 900, 1800, 3600, 7200, 14400)


def tick_step_s(span_s: float, most: int = 10) -> int:
    """The smallest round step that gives at most ``most`` ticks over ``span_s``."""
    return next((s for s in STEPS_S if span_s / s <= most), STEPS_S[-1])


def hmmss(seconds: float) -> str:
    """0:04:44 (whole seconds, as the terminal's event lines and the report's tables show them)."""
    h, rest = divmod(int(seconds), 3600)
    return f"{h}:{rest // 60:02d}:{rest % 60:02d}"


def hmm(seconds: float) -> str:
    sign, m = ("−" if seconds < 0 else ""), int(round(abs(seconds) / 60))
    return f"{sign}{m // 60}:{m % 60:02d}"


def hour_axis(ax: Any, span_s: float) -> None:
    """The x axis of matplotlib's ``ax`` in h:mm with round ticks."""
    from matplotlib.ticker import FuncFormatter, MultipleLocator

    ax.xaxis.set_major_locator(MultipleLocator(tick_step_s(span_s)))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: hmm(v)))

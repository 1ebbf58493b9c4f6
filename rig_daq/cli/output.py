"""Readable tables and JSON for the command line."""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Iterable, Sequence
from typing import Any


def quantity(value: float | None, digits: int = 1, unit: str = "") -> str:
    """``1514.6 W``, or ``—`` (no unit) when the value is unknown."""
    return "—" if value is None else f"{value:.{digits}f}{' ' + unit if unit else ''}"


def fmt(value: Any) -> str:
    """A cell: floats with two decimals (small ones with three significant digits)."""
    if value is None:
        return "never"
    if isinstance(value, float) and math.isfinite(value):
        return f"{value:.3g}" if value and abs(value) < 0.01 else f"{value:.2f}"
    return str(value)


def table(rows: Iterable[Sequence[Any]], header: Sequence[str] | None = None) -> str:
    """Rows aligned in columns: text left, numbers right."""
    cells = [[fmt(c) for c in row] for row in rows]
    if header:
        cells.insert(0, list(header))
    widths = [max(len(r[i]) for r in cells) for i in range(len(cells[0]))]
    numeric = [all(_is_number(r[i]) for r in cells[1 if header else 0:]) for i in range(len(widths))]
    lines = []
    for n, row in enumerate(cells):
        lines.append("  ".join(c.rjust(w) if numeric[i] else c.ljust(w)
                               for i, (c, w) in enumerate(zip(row, widths, strict=True))).rstrip())
        if header and n == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return text == "never"
    return True


def emit_json(data: Any) -> None:
    json.dump(data, sys.stdout, indent=2)
    sys.stdout.write("\n")


def note(message: str) -> None:
    print(f"note: {message}", file=sys.stderr)


def estimate_words(prediction: dict[str, Any]) -> str:
    """A model estimate (rig_daq.prediction) in one line for a terminal: "tyre limit in 1.9 h", or
    "no limit before the end of braking"."""
    if prediction.get("limit") is None:
        return "no limit before the end of braking"
    return f"{prediction['limit']} limit in {prediction['limit_in_s'] / 3600:.1f} h"

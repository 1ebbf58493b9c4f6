"""What every legacy reader returns: one source's samples on its own PC's clock."""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any
from zoneinfo import ZoneInfo

import numpy as np


class LegacyFileError(ValueError):
    """An old-rig file that cannot be imported; the message names the file (and line)."""

    def __init__(self, path: Path | str, why: str, line: int | None = None) -> None:
        where = f"{path}: line {line}" if line is not None else f"{path}"
        super().__init__(f"{where}: {why}")


@dataclass
class Source:
    """One source's samples: ``clock_s`` in seconds since 1970 on its own PC's clock (or, when
    ``has_clock`` is False, seconds from its first sample), one array per quantity."""

    kind: str                       # thermocouples | plc | camera
    files: list[Path]
    clock_s: np.ndarray
    values: dict[str, np.ndarray]
    has_clock: bool = True
    extra: dict[str, Any] = field(default_factory=dict)


def local_epoch(moment: datetime, zone: ZoneInfo) -> float:
    """Seconds since 1970 of a wall-clock time read in ``zone`` (an aware time keeps its own)."""
    if moment.tzinfo is None:
        moment = moment.replace(tzinfo=zone)
    return moment.timestamp()


def check_forward(path: Path, clock_s: np.ndarray, first_line: int = 2, lines: np.ndarray | None = None) -> None:
    """LegacyFileError at the first sample whose time is before the one above it."""
    back = np.flatnonzero(np.diff(clock_s) < 0)
    if back.size:
        i = int(back[0]) + 1
        line = int(lines[i]) if lines is not None else first_line + i
        raise LegacyFileError(path, f"time runs backwards ({clock_s[i] - clock_s[i - 1]:+.3f} s after the "
                                    "row above); the file was edited or two logs were joined out of order", line)

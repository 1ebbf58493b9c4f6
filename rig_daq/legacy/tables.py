"""Plain CSV logs with a time column (the PLC GUI's, a thermocouple CSV), through pandas."""

from __future__ import annotations

from pathlib import Path
from zoneinfo import ZoneInfo

import numpy as np
import pandas as pd

from .sources import LegacyFileError, check_forward


def _delimiter(path: Path, header: str, given: str) -> str:
    if given:
        return given
    counts = {sep: header.count(sep) for sep in (",", ";", "\t")}
    sep = max(counts, key=counts.get)
    if counts[sep] == 0:
        raise LegacyFileError(path, "the first line has no comma, semicolon or tab: not a CSV log", 1)
    return sep


def read_table(path: Path, time_column: str, time_format: str, columns: dict[str, str], zone: ZoneInfo,
               delimiter: str = "", decimal: str = ".", what: str = "log") -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(seconds since 1970 on the file's clock, {quantity: values}) of a CSV log; ``columns`` maps
    our quantity names to the file's column names. Every fault is a LegacyFileError naming the line."""
    try:
        with path.open(encoding="utf-8-sig", errors="strict") as handle:
            header = handle.readline().rstrip("\r\n")
    except (OSError, UnicodeDecodeError) as exc:
        raise LegacyFileError(path, f"cannot be read as text ({exc})") from None
    if not header:
        raise LegacyFileError(path, f"is empty: not a {what}")
    sep = _delimiter(path, header, delimiter)
    names = [c.strip() for c in header.split(sep)]
    wanted = {time_column: "time", **{column: quantity for quantity, column in columns.items()}}
    missing = [column for column in wanted if column not in names]
    if missing:
        raise LegacyFileError(path, f"no column {', '.join(map(repr, missing))} in the header (it has "
                                    f"{', '.join(map(repr, names))}); name the columns in legacy.toml", 1)
    try:
        frame = pd.read_csv(path, sep=sep, usecols=list(wanted), dtype=str,   # text: numbers are parsed below
                            skipinitialspace=True, encoding="utf-8-sig", keep_default_na=False)
    except (pd.errors.ParserError, ValueError) as exc:
        raise LegacyFileError(path, f"not a readable CSV {what} ({exc})") from None
    if frame.empty:
        raise LegacyFileError(path, f"has a header but no rows: not a {what}")
    line = lambda i: int(i) + 2  # noqa: E731  (row 0 is line 2, under the header)
    with path.open("rb") as handle:
        handle.seek(max(path.stat().st_size - 1, 0))
        cut = handle.read(1) not in (b"\n", b"\r")

    def cut_off(i: int) -> None:
        """A bad last row of a file that does not end with a line end: the file was cut there."""
        if cut and i == len(frame) - 1:
            raise LegacyFileError(path, "the last row is cut off (truncated file?)", line(i))

    stamps = pd.to_datetime(frame[time_column].str.strip(), format=time_format, errors="coerce")
    bad = np.flatnonzero(stamps.isna().to_numpy())
    if bad.size:
        i = bad[0]
        cut_off(i)
        cell = frame[time_column].iloc[i]
        if not isinstance(cell, str) or not cell.strip():
            raise LegacyFileError(path, "the row has no time (a cut-off row: truncated file?)", line(i))
        raise LegacyFileError(path, f"time {cell!r} does not match the format {time_format!r} (set the "
                                    "time format in legacy.toml)", line(i))
    if stamps.dt.tz is None:
        stamps = stamps.dt.tz_localize(zone, ambiguous="NaT", nonexistent="NaT")
        bad = np.flatnonzero(stamps.isna().to_numpy())
        if bad.size:
            raise LegacyFileError(path, f"time {frame[time_column].iloc[bad[0]]!r} does not exist or is ambiguous in "
                                        f"{zone.key} (a daylight-saving change)", line(bad[0]))
    clock_s = stamps.to_numpy(dtype="datetime64[ns]").astype(np.int64) / 1e9
    if clock_s.size > 1 and clock_s[-1] < clock_s[-2]:
        cut_off(len(frame) - 1)   # "12:12:3" of a cut "12:12:34" still parses
    check_forward(path, clock_s)
    values = {}
    for column, quantity in wanted.items():
        if quantity == "time":
            continue
        text = frame[column].str.strip()
        if decimal != ".":
            text = text.str.replace(decimal, ".", regex=False)
        numbers = pd.to_numeric(text, errors="coerce").to_numpy(dtype=float)
        bad = np.flatnonzero(~np.isfinite(numbers))
        if bad.size:
            i = bad[0]
            cut_off(i)
            cell = frame[column].iloc[i]
            empty = not isinstance(cell, str) or not cell.strip()
            why = "is empty (a cut-off row: truncated file?)" if empty else f"{cell!r} is not a number"
            raise LegacyFileError(path, f"column {column!r} {why}", line(i))
        values[quantity] = numbers
    return clock_s, values

"""The LabVIEW program's thermocouple logs: LVM (lvm-read), TDMS (npTDMS) or a plain CSV.

Times follow NI's LVM specification: with Time_Pref "Absolute" the X values are seconds since
1904-01-01 00:00 UTC (LabVIEW's epoch); with "Relative" they count from the segment's Date and
Time, read on the PC's clock. A TDMS waveform starts at its wf_start_time, which is UTC.
"""

from __future__ import annotations

import re
from datetime import UTC, datetime, timedelta
from pathlib import Path

import lvm_read
import numpy as np

from .mapping import LegacyMap
from .sources import LegacyFileError, Source, check_forward, local_epoch
from .tables import read_table

LABVIEW_EPOCH_S = datetime(1904, 1, 1, tzinfo=UTC).timestamp()


def _lvm_datetime(path: Path, date: str, time: str, decimal: str) -> datetime:
    time = time.strip().replace(decimal, ".")
    match = re.fullmatch(r"(\d{1,2}):(\d{2}):(\d{2})(?:\.(\d+))?", time)
    try:
        day = datetime.strptime(date.strip(), "%Y/%m/%d")
        if match is None:
            raise ValueError(time)
    except ValueError:
        raise LegacyFileError(path, f"segment Date {date!r} / Time {time!r} are not yyyy/mm/dd and hh:mm:ss") from None
    hours, minutes, seconds, fraction = match.groups()
    return day + timedelta(hours=int(hours), minutes=int(minutes), seconds=int(seconds) + float(f"0.{fraction or 0}"))


def _first(value: object) -> str:
    return value[0] if isinstance(value, list) else str(value)


def read_lvm(path: Path, legacy: LegacyMap) -> Source:
    try:
        with path.open("rb") as handle:
            start = handle.read(64)
    except OSError as exc:
        raise LegacyFileError(path, f"cannot be read ({exc.strerror})") from None
    if not start.lstrip(b"\xef\xbb\xbf").startswith(b"LabVIEW Measurement"):
        raise LegacyFileError(path, "does not start with 'LabVIEW Measurement': not an LVM file", 1)
    try:
        lvm = lvm_read.read(str(path), read_from_pickle=False, dump_file=False)   # no .pkl left by the original
    except (ValueError, SyntaxError, IndexError, KeyError) as exc:
        raise LegacyFileError(path, f"not a readable LVM file ({exc})") from None
    text_lines = path.read_text(encoding="utf-8", errors="ignore").split("\n")
    data_lines = [n + 2 for n, line in enumerate(text_lines) if line.startswith("X_Value")]   # 1-based, first row
    decimal = lvm.get("Decimal_Separator", ".") or "."
    relative = lvm.get("Time_Pref", "Relative").strip() != "Absolute"
    wanted = legacy.thermocouples.channels
    clocks, lines, values = [], [], {name: [] for name in wanted}
    for s in range(lvm["Segments"]):
        segment = lvm[s]
        names = [n.strip() for n in segment.get("Channel names", [])]
        data = segment.get("data")
        if data is None or not names:
            raise LegacyFileError(path, f"segment {s + 1} has no X_Value header line (truncated?)")
        first_line = data_lines[s] if s < len(data_lines) else 0
        rows = data.shape[0]
        samples = segment.get("Samples")
        if isinstance(samples, list) and samples and np.isfinite(samples[0]) and rows < int(samples[0]):
            raise LegacyFileError(path, f"segment {s + 1} holds {rows} rows, its header says Samples "
                                        f"{int(samples[0])} (truncated file?)", first_line + rows)
        for name, column in wanted.items():
            if column not in names:
                raise LegacyFileError(path, f"segment {s + 1} has no channel {column!r} (it has "
                                            f"{', '.join(n for n in names if n != 'X_Value')}); set "
                                            f"[thermocouples].channels.{name} in legacy.toml")
            values[name].append(data[:, names.index(column)])
        if names[0] == "X_Value":
            x = data[:, 0]
        else:
            x0, dx = segment.get("X0", [0.0]), segment.get("Delta_X", [np.nan])
            x = x0[0] + dx[0] * np.arange(rows)
        if relative:
            x = x + local_epoch(_lvm_datetime(path, _first(segment.get("Date", lvm.get("Date", ""))),
                                              _first(segment.get("Time", lvm.get("Time", ""))), decimal), legacy.zone)
        else:
            x = x + LABVIEW_EPOCH_S
        clocks.append(x)
        lines.append(first_line + np.arange(rows))
    clock_s, line_of = np.concatenate(clocks), np.concatenate(lines)
    columns = {name: np.concatenate(parts) for name, parts in values.items()}
    _check_cells(path, clock_s, columns, line_of)
    check_forward(path, clock_s, lines=line_of)
    return Source("thermocouples", [path], clock_s, columns)


def _check_cells(path: Path, clock_s: np.ndarray, columns: dict[str, np.ndarray], lines: np.ndarray) -> None:
    finite = np.isfinite(clock_s)
    for name, column in columns.items():
        finite &= np.isfinite(column)
        if not finite.all():
            i = int(np.flatnonzero(~finite)[0])
            last = i == clock_s.size - 1
            why = "an empty or non-numeric cell" + (" in the last row (truncated file?)" if last else "")
            raise LegacyFileError(path, f"{why} (the {name} channel or the time)", int(lines[i]))


def read_tdms(path: Path, legacy: LegacyMap) -> Source:
    from nptdms import TdmsFile

    try:
        tdms = TdmsFile.read(path)
    except Exception as exc:   # npTDMS raises ValueError, struct.error, EOFError… on foreign or cut files
        raise LegacyFileError(path, f"not a readable TDMS file ({type(exc).__name__}: {exc})") from None
    channels = {channel.name: channel for group in tdms.groups() for channel in group.channels()}
    clock_s, columns, length = None, {}, None
    for name, wanted in legacy.thermocouples.channels.items():
        channel = channels.get(wanted)
        if channel is None:
            raise LegacyFileError(path, f"no channel {wanted!r} in any group (it has {', '.join(channels) or 'none'}); "
                                        f"set [thermocouples].channels.{name} in legacy.toml")
        data = np.asarray(channel[:], dtype=float)
        if length is not None and data.size != length:
            raise LegacyFileError(path, f"channel {wanted!r} holds {data.size} values, the others {length} "
                                        "(a cut-off write: truncated file?)")
        length = data.size
        columns[name] = data
        if clock_s is None:
            props = channel.properties
            if "wf_start_time" not in props or "wf_increment" not in props:
                raise LegacyFileError(path, f"channel {wanted!r} has no waveform timing (wf_start_time, "
                                            "wf_increment): its samples cannot be placed in time")
            start = np.datetime64(props["wf_start_time"], "ns").astype(np.int64) / 1e9   # UTC by the TDMS spec
            clock_s = start + float(props.get("wf_start_offset", 0.0)) + float(props["wf_increment"]) * np.arange(
                data.size)
    if not length:
        raise LegacyFileError(path, "holds no thermocouple samples")
    _check_cells(path, clock_s, columns, np.arange(length) + 1)
    return Source("thermocouples", [path], clock_s, columns)


def read_csv_log(path: Path, legacy: LegacyMap) -> Source:
    m = legacy.thermocouples
    clock_s, columns = read_table(path, m.time_column, m.time_format, m.channels, legacy.zone, m.delimiter,
                                  m.decimal, what="thermocouple log")
    return Source("thermocouples", [path], clock_s, columns)


READERS = {".lvm": read_lvm, ".tdms": read_tdms, ".csv": read_csv_log, ".txt": read_csv_log}


def read_thermocouples(paths: list[Path], legacy: LegacyMap) -> Source:
    """All the thermocouple files of one test, joined in time order."""
    parts = []
    for path in paths:
        reader = READERS.get(path.suffix.lower())
        if reader is None:
            raise LegacyFileError(path, f"unknown thermocouple log type {path.suffix!r}: .lvm, .tdms or .csv")
        parts.append(reader(path, legacy))
    parts.sort(key=lambda part: part.clock_s[0])
    for before, after in zip(parts, parts[1:], strict=False):
        if after.clock_s[0] < before.clock_s[-1]:
            raise LegacyFileError(after.files[0], f"overlaps {before.files[0].name} in time: two logs of the "
                                                  "same channels cannot be joined")
    return Source("thermocouples", [p.files[0] for p in parts], np.concatenate([p.clock_s for p in parts]),
                  {name: np.concatenate([p.values[name] for p in parts]) for name in parts[0].values})

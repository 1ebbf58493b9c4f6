"""The PLC GUI's 1 Hz CSV (speed, power, force, torque, pressure), through the site's column map."""

from __future__ import annotations

from pathlib import Path

from .mapping import LegacyMap
from .sources import LegacyFileError, Source
from .tables import read_table


def read_plc_log(path: Path, legacy: LegacyMap) -> Source:
    m = legacy.plc
    if not path.exists():
        raise LegacyFileError(path, "does not exist")
    clock_s, values = read_table(path, m.time_column, m.time_format, m.columns, legacy.zone, m.delimiter,
                                 m.decimal, what="PLC GUI log")
    if clock_s.size < 60:
        raise LegacyFileError(path, f"holds only {clock_s.size} rows: a test's PLC log has one a second")
    return Source("plc", [path], clock_s, values)

"""The export formats and the one entry point to them (`rig-daq export`, REST)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from . import FORMAT_NAMES
from .archive import write_csv_zip, write_parquet
from .common import ExportError, finished_run
from .mdf4 import write_mdf4

FORMATS: dict[str, Callable[..., Path]] = {"mdf4": write_mdf4, "csv-zip": write_csv_zip, "parquet": write_parquet}
assert tuple(FORMATS) == FORMAT_NAMES


def export(folder: str | Path, fmt: str, out: str | Path, **options: Any) -> Path:
    """``folder`` (a finished run) written to ``out`` as ``fmt``; ExportError for a bad format, the
    record's errors (rig_daq.record.RunNotReadable) for a run that cannot be read whole."""
    if fmt not in FORMATS:
        raise ExportError(f"unknown format {fmt!r}: one of {', '.join(FORMATS)}")
    return FORMATS[fmt](finished_run(folder), Path(out), **options)

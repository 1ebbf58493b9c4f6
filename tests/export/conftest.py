"""Helpers of the export tests, and a run folder written by hand whose values the tests know (the
completed and aborted simulated runs they export are tests/conftest.py's)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from tests.conftest import rig_daq

RECORD_SUFFIXES = (".parquet",)   # derived files: not the record, not exported


def same_values(csv: Any, other: Any, dtype: str) -> bool:
    """A CSV column (as read_csv gives it) equal to the same column read back by another format's
    library, by the schema's dtype: floats with NaN for empty cells, text (bytes or str, empty for
    none), integers and flags as integers."""
    if dtype == "float64":
        return np.array_equal(np.asarray(csv, dtype=float), np.asarray(other, dtype=float), equal_nan=True)
    if dtype == "string":
        def text(v: Any) -> str:
            return "" if v is None or v != v else v.decode() if isinstance(v, bytes) else str(v)
        return [text(v) for v in csv] == [text(v) for v in other]
    return np.asarray(csv).astype(int).tolist() == np.asarray(other).astype(int).tolist()


def record_files(folder: Path) -> list[Path]:
    """Every file of the run's record, as the test sees the folder (not its derived Parquet twins)."""
    return sorted(p for p in folder.rglob("*") if p.is_file() and p.suffix not in RECORD_SUFFIXES)


__all__ = ["record_files", "rig_daq", "same_values"]

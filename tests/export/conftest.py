"""Finished runs to export and report: a completed and an aborted `rig-daq run --sim` (seconds each),
and a run folder written by hand whose values the tests know."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.conftest import made_once
from tests.store.conftest import rig_daq, sim_run

RECORD_SUFFIXES = (".parquet",)   # derived files: not the record, not exported


def _made_once(tmp_path_factory: pytest.TempPathFactory, name: str, *extra: object, **options: object) -> Path:
    with made_once(tmp_path_factory, f"export-{name}") as (data, to_make):
        if to_make:
            sim_run(data, "lab-a", *extra, **options)
    return next(p for p in data.iterdir() if (p / "run.json").is_file())


@pytest.fixture(scope="session")
def completed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short simulated test that completed (read only: every worker shares it)."""
    return _made_once(tmp_path_factory, "completed", "--operator", "T. Ndlovu")


@pytest.fixture(scope="session")
def aborted(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Stopped by a brake limit lowered to 40 °C (reason given), a minute or so into braking."""
    folder = _made_once(tmp_path_factory, "aborted", "--brake-limit", 40, braking_h=0.2)
    assert json.loads((folder / "run.json").read_text())["outcome"] == "aborted"
    return folder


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

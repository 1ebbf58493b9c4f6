"""Each finished run's CSVs get a Parquet twin (pyarrow, zstd, typed columns from the schema, the
unit and meaning of each column in its field metadata, run.json's key fields in the file's), read
back and checked equal to the CSV before it counts; then `run.parquet`, the run's one row in the
catalog, written last. The CSVs stay the record: everything here is derived and can be rebuilt.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from rig_daq.figures import RUN_SCHEMA, rows_column, run_row
from rig_daq.record import RUN_ROW, NotARunFolder, RunNotReadable, RunRecord, fresh_twin, twin_name
from rig_daq.runfolder import replace_atomically
from rig_daq.schema import FILES, Column, RunMeta

__all__ = ["RUN_ROW", "StoreError", "fresh_twin", "rows_column", "twin_name", "write_twins"]
_ARROW = {"float64": pa.float64(), "int64": pa.int64(), "bool": pa.bool_(), "string": pa.string()}
META_KEY = b"rig_daq.run"


class StoreError(ValueError):
    """A run that cannot be stored or published as it is; the message names the file or the run."""


def _identity(meta: RunMeta) -> dict[str, Any]:
    keys = ("id", "rig", "source", "wheel", "outcome", "abort_reason", "started_utc", "ended_utc", "schema_version")
    return {**{k: getattr(meta, k) for k in keys}, "braking_power_w": meta.setpoints.braking_power_w}


def _field(column: Column) -> pa.Field:
    return pa.field(column.name, _ARROW[column.dtype], metadata={"unit": column.unit,
                                                                 "description": column.description,
                                                                 "origin": column.origin})


def _arrow(frame: pd.DataFrame, name: str, rig: str, run_id: str, meta: RunMeta) -> pa.Table:
    described = FILES[name]
    columns = [c for c in described.columns if c.name in frame.columns]
    arrays = [pa.array([rig] * len(frame), pa.string()), pa.array([run_id] * len(frame), pa.string())]
    for c in columns:
        values = frame[c.name]
        if c.dtype == "bool":
            values = values.astype("boolean")
        elif c.dtype == "int64":
            values = values.astype("Int64")
        elif c.dtype == "string":
            values = values.astype(object).where(values.notna(), None)
        arrays.append(pa.Array.from_pandas(values, type=_ARROW[c.dtype]))
    schema = pa.schema([pa.field("rig", pa.string(), metadata={"description": "the rig's name"}),
                        pa.field("run_id", pa.string(), metadata={"description": "the run's id"}),
                        *(_field(c) for c in columns)],
                       metadata={META_KEY: json.dumps(_identity(meta)).encode()})
    return pa.Table.from_arrays(arrays, schema=schema)


def _same(csv: pd.DataFrame, back: pd.DataFrame, name: str, path: Path) -> None:
    """The twin read back holds the CSV's values, column by column (NaN where the CSV cell was empty)."""
    if len(csv) != len(back):
        raise StoreError(f"{path}: {len(back)} rows read back, the CSV has {len(csv)}")
    for c in FILES[name].columns:
        if c.name not in csv.columns:
            continue
        a, b = csv[c.name], back[c.name]
        if c.dtype == "float64":
            ok = np.array_equal(a.to_numpy(dtype=float), b.to_numpy(dtype=float), equal_nan=True)
        else:
            kind = {"bool": "boolean", "int64": "Int64", "string": "string"}[c.dtype]
            ok = a.astype(kind).equals(b.astype(kind))
        if not ok:
            raise StoreError(f"{path}: column {c.name} read back differs from {name}")


def _write(table: pa.Table, path: Path) -> None:
    replace_atomically(path, lambda tmp: pq.write_table(table, tmp, compression="zstd", row_group_size=1_000_000))


def write_twin(frame: pd.DataFrame, name: str, rig: str, run_id: str, meta: RunMeta, path: Path) -> None:
    """``frame`` (the CSV ``name`` as read) as Parquet at ``path``, read back and checked equal to it."""
    _write(_arrow(frame, name, rig, run_id, meta), path)
    _same(frame, pq.read_table(path).to_pandas(), name, path)


def twin_problems(folder: Path) -> list[str]:
    """What is wrong with the run's stored Parquet files, in words (none: each opens, has the columns the
    schema describes and as many rows as the run row says its CSV had)."""
    folder = Path(folder)
    try:
        (row,) = pq.read_table(folder / RUN_ROW).to_pylist()
    except (OSError, ValueError, pa.ArrowException) as exc:
        return [f"{folder / RUN_ROW} cannot be read: {exc}"]
    problems = []
    for name, described in FILES.items():
        path = folder / twin_name(name)
        try:
            parquet = pq.ParquetFile(path)
            names, rows = parquet.schema_arrow.names, parquet.metadata.num_rows
        except (OSError, ValueError, pa.ArrowException) as exc:
            problems.append(f"{path} cannot be read: {exc}")
            continue
        if names != ["rig", "run_id", *described.names]:
            problems.append(f"{path} has the columns {names}, not the schema's")
        elif rows != (expected := row.get(rows_column(name))):
            problems.append(f"{path} has {rows} rows, its CSV had {expected}")
    return problems


def checksum(folder: Path) -> str:
    """sha256 of the run's data: its CSVs' bytes in the schema's order (the same run has the same one)."""
    digest = hashlib.sha256()
    for name in FILES:
        path = folder / name
        digest.update(name.encode())
        if path.exists():
            with path.open("rb") as handle:
                for block in iter(lambda: handle.read(1 << 20), b""):
                    digest.update(block)
    return digest.hexdigest()


def write_twins(folder: Path) -> dict[str, Any]:
    """Every CSV's twin, checked, then run.parquet; the run row. StoreError names what is wrong."""
    folder = Path(folder)
    try:
        record = RunRecord(folder).finished()
    except NotARunFolder as exc:
        raise StoreError(str(exc)) from None
    except RunNotReadable as exc:   # still running, or a file missing
        raise StoreError(f"{exc}; only finished, whole runs are stored") from None
    (folder / RUN_ROW).unlink(missing_ok=True)   # out of the catalog until every twin is made anew
    frames = {}
    try:
        for name in FILES:
            try:
                frame = record.csv(name)
            except (ValueError, pd.errors.ParserError) as exc:
                raise StoreError(f"{folder / name}: unreadable ({exc})") from None
            write_twin(frame, name, record.rig, record.id, record.meta, folder / twin_name(name))
            frames[name] = frame.sort_values("t_s", kind="stable")   # the figures read streams in time order
        row = run_row(record.meta, frames, checksum(folder))
        _write(pa.Table.from_pylist([row], schema=RUN_SCHEMA), folder / RUN_ROW)
    except BaseException:
        remove_twins(folder)   # no twin is left that was not checked, and no run row without its twins
        raise
    return row


def remove_twins(folder: Path) -> None:
    for path in [folder / RUN_ROW, *(folder / twin_name(n) for n in FILES)]:
        path.unlink(missing_ok=True)



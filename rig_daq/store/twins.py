"""Each finished run's CSVs get a Parquet twin (pyarrow, zstd, typed columns from the schema, the
unit and meaning of each column in its field metadata, run.json's key fields in the file's), read
back and checked equal to the CSV before it counts; then `run.parquet`, the run's one row in the
catalog, written last. The CSVs stay the record: everything here is derived and can be rebuilt.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from rig_daq.runfolder import RUN_JSON, read_run, read_table, replace_atomically
from rig_daq.schema import FILES, Column

RUN_ROW = "run.parquet"
_ARROW = {"float64": pa.float64(), "int64": pa.int64(), "bool": pa.bool_(), "string": pa.string()}
META_KEY = b"rig_daq.run"


class StoreError(ValueError):
    """A run that cannot be stored or published as it is; the message names the file or the run."""


def twin_name(csv: str) -> str:
    return csv.removesuffix(".csv") + ".parquet"


def rows_column(csv: str) -> str:
    """The run row's column that counts ``csv``'s rows."""
    return f"rows_{csv.removesuffix('.csv')}"


def _identity(meta: dict[str, Any]) -> dict[str, Any]:
    keys = ("id", "rig", "source", "wheel", "outcome", "abort_reason", "started_utc", "ended_utc", "schema_version")
    return {**{k: meta.get(k) for k in keys}, "braking_power_w": (meta.get("setpoints") or {}).get("braking_power_w")}


def _field(column: Column) -> pa.Field:
    return pa.field(column.name, _ARROW[column.dtype], metadata={"unit": column.unit,
                                                                 "description": column.description,
                                                                 "origin": column.origin})


def _arrow(frame: pd.DataFrame, name: str, rig: str, run_id: str, meta: dict[str, Any]) -> pa.Table:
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


def write_twin(frame: pd.DataFrame, name: str, rig: str, run_id: str, meta: dict[str, Any], path: Path) -> None:
    """``frame`` (the CSV ``name`` as read) as Parquet at ``path``, read back and checked equal to it."""
    _write(_arrow(frame, name, rig, run_id, meta), path)
    _same(frame, pq.read_table(path).to_pandas(), name, path)


def fresh_twin(folder: Path, csv: str) -> Path | None:
    """The twin of ``csv`` when it is as new as the CSV (or the CSV is gone, as in a store that keeps
    Parquet only); None when it must be made anew."""
    twin, source = folder / twin_name(csv), folder / csv
    if not twin.exists():
        return None
    return twin if not source.exists() or twin.stat().st_mtime_ns >= source.stat().st_mtime_ns else None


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
    meta = read_run(folder)
    if meta is None:
        raise StoreError(f"{folder} has no readable {RUN_JSON}: not a run folder")
    if meta.get("outcome") == "running":
        raise StoreError(f"{folder}: the run is still running; only finished runs are stored")
    missing = [name for name in FILES if not (folder / name).is_file()]
    if missing:
        raise StoreError(f"{folder}: {', '.join(missing)} missing; a run folder has every one of "
                         f"{', '.join(FILES)}")
    rig, run_id = meta.get("rig") or "unnamed", meta.get("id") or folder.name
    (folder / RUN_ROW).unlink(missing_ok=True)   # out of the catalog until every twin is made anew
    frames = {}
    try:
        for name in FILES:
            try:
                frame = read_table(folder, name)
            except (ValueError, pd.errors.ParserError) as exc:
                raise StoreError(f"{folder / name}: unreadable ({exc})") from None
            write_twin(frame, name, rig, run_id, meta, folder / twin_name(name))
            frames[name] = frame
        row = run_row(meta, frames, checksum(folder))
        _write(pa.Table.from_pylist([row], schema=RUN_SCHEMA), folder / RUN_ROW)
    except BaseException:
        remove_twins(folder)   # no twin is left that was not checked, and no run row without its twins
        raise
    return row


def remove_twins(folder: Path) -> None:
    for path in [folder / RUN_ROW, *(folder / twin_name(n) for n in FILES)]:
        path.unlink(missing_ok=True)


# -- the run's row ------------------------------------------------------------------------------
RUN_SCHEMA = pa.schema([
    ("rig", pa.string()), ("run_id", pa.string()), ("wheel", pa.string()), ("braking_power_w", pa.float64()),
    ("source", pa.string()), ("outcome", pa.string()), ("reason", pa.string()),
    ("started_utc", pa.timestamp("ms", tz="UTC")), ("ended_utc", pa.timestamp("ms", tz="UTC")),
    ("operator", pa.string()), ("drills", pa.bool_()), ("brake_limit_c", pa.float64()), ("tyre_limit_c", pa.float64()),
    ("limits_raised", pa.bool_()),
    ("shoe_max_c", pa.float64()), ("beam_max_c", pa.float64()), ("rim_max_c", pa.float64()),
    ("tyre_avg_max_c", pa.float64()), ("tyre_max_max_c", pa.float64()),
    ("brake_on_t_s", pa.float64()), ("limit_tripped", pa.string()), ("limit_trip_after_brake_on_s", pa.float64()),
    ("brake_limit_reached_after_brake_on_s", pa.float64()), ("tyre_limit_reached_after_brake_on_s", pa.float64()),
    ("free_roll_power_w", pa.float64()), ("braking_power_start_w", pa.float64()),
    ("braking_power_end_w", pa.float64()), ("braking_power_drift_w", pa.float64()),
    ("predicted_limit", pa.string()), ("predicted_limit_in_s", pa.float64()), ("prediction_error_s", pa.float64()),
    ("schema_version", pa.int64()), ("checksum", pa.string()),
    *((rows_column(name), pa.int64()) for name in FILES),   # each stream's rows: a reader checks
])
_DRIFT_WINDOW_S = 300.0   # the braking power's first and last five minutes (the CLI's summary shows the same)


def _max(frame: pd.DataFrame, column: str) -> float | None:
    values = frame[column].dropna() if column in frame else pd.Series(dtype=float)
    return None if values.empty else float(values.max())


def _timestamp(text: str | None) -> pd.Timestamp | None:
    return None if not text else pd.Timestamp(text)


def _finite(value: Any) -> float | None:
    return None if value is None or not isinstance(value, int | float) or not math.isfinite(value) else float(value)


def _reached(frame: pd.DataFrame, column: str, limit: float | None, brake_on: float | None) -> float | None:
    """Seconds from brake-on to the first sample past ``limit`` (an imported run's old rig never stopped there)."""
    if limit is None or brake_on is None or column not in frame:
        return None
    past = frame.loc[(frame["t_s"] >= brake_on) & (frame[column] > limit), "t_s"]
    return None if past.empty else float(past.iloc[0]) - brake_on


def run_row(meta: dict[str, Any], frames: dict[str, pd.DataFrame], digest: str) -> dict[str, Any]:
    """The key figures of one run, from its run.json and its files."""
    plc, tcs, thermal, events = (frames[n] for n in ("plc.csv", "thermocouples.csv", "thermal.csv", "events.csv"))
    braking = plc[plc["phase"] == "braking"] if "phase" in plc else plc.iloc[0:0]
    brake_on = float(braking["t_s"].iloc[0]) if len(braking) else None
    power = braking[["t_s", "braking_power_w"]].dropna() if len(braking) else braking
    start = end = None
    if len(power):
        t = power["t_s"]
        start = float(power.loc[t <= t.iloc[0] + _DRIFT_WINDOW_S, "braking_power_w"].mean())
        end = float(power.loc[t >= t.iloc[-1] - _DRIFT_WINDOW_S, "braking_power_w"].mean())
    tripped, trip_after = None, None
    limits_hit = events[(events["kind"] == "limit") & events["message"].str.startswith("abort:")] \
        if len(events) else events
    if len(limits_hit):
        message = str(limits_hit["message"].iloc[0])
        tripped = "brake" if "brake" in message else "tyre" if "tyre" in message else "other"
        if brake_on is not None:
            trip_after = float(limits_hit["t_s"].iloc[0]) - brake_on
    prediction = meta.get("prediction_at_brake_on") or {}
    predicted_in = _finite(prediction.get("limit_in_s"))
    error = None
    if predicted_in is not None and trip_after is not None and prediction.get("limit") == tripped:
        error = predicted_in - trip_after
    limits, setpoints = meta.get("limits") or {}, meta.get("setpoints") or {}
    return {
        "rig": meta.get("rig") or "unnamed", "run_id": meta.get("id"), "wheel": meta.get("wheel"),
        "braking_power_w": _finite(setpoints.get("braking_power_w")), "source": meta.get("source"),
        "outcome": meta.get("outcome"), "reason": meta.get("abort_reason"),
        "started_utc": _timestamp(meta.get("started_utc")), "ended_utc": _timestamp(meta.get("ended_utc")),
        "operator": meta.get("operator") or "", "drills": bool(meta.get("drills")),
        "brake_limit_c": _finite(limits.get("brake_c")), "tyre_limit_c": _finite(limits.get("tyre_c")),
        "limits_raised": bool(limits.get("raised")),
        "shoe_max_c": _max(tcs, "shoe_c"), "beam_max_c": _max(tcs, "beam_c"), "rim_max_c": _max(thermal, "rim_c"),
        "tyre_avg_max_c": _max(thermal, "tyre_avg_c"), "tyre_max_max_c": _max(thermal, "tyre_max_c"),
        "brake_on_t_s": brake_on, "limit_tripped": tripped, "limit_trip_after_brake_on_s": trip_after,
        "brake_limit_reached_after_brake_on_s": _reached(tcs, "shoe_c", _finite(limits.get("brake_c")), brake_on),
        "tyre_limit_reached_after_brake_on_s": _reached(thermal, "tyre_avg_c", _finite(limits.get("tyre_c")),
                                                        brake_on),
        "free_roll_power_w": _finite(setpoints.get("free_roll_power_w")), "braking_power_start_w": start,
        "braking_power_end_w": end, "braking_power_drift_w": None if start is None else end - start,
        "predicted_limit": prediction.get("limit"), "predicted_limit_in_s": predicted_in,
        "prediction_error_s": error, "schema_version": int(meta.get("schema_version") or 1), "checksum": digest,
        **{rows_column(name): len(frame) for name, frame in frames.items()},
    }

"""A run's key figures: the one row the store's catalog holds of it (`run_row`, its columns
`RUN_SCHEMA`), worked out from run.json and the run's streams. `RunRecord.figures()` reads them, the
store writes them (run.parquet), the CLI's end-of-run summary prints them.
"""

from __future__ import annotations

import math
from typing import Any

import pandas as pd
import pyarrow as pa

from rig_daq.schema import FILES, RunMeta


def rows_column(csv: str) -> str:
    """The run row's column that counts ``csv``'s rows."""
    return f"rows_{csv.removesuffix('.csv')}"


RUN_SCHEMA = pa.schema([
    ("rig", pa.string()), ("run_id", pa.string()), ("wheel", pa.string()), ("braking_power_w", pa.float64()),
    ("source", pa.string()), ("plant", pa.string()), ("outcome", pa.string()), ("reason", pa.string()),
    ("started_utc", pa.timestamp("ms", tz="UTC")), ("ended_utc", pa.timestamp("ms", tz="UTC")),
    ("operator", pa.string()), ("started_by", pa.string()), ("started_by_role", pa.string()),
    ("aborted_by", pa.string()), ("aborted_by_role", pa.string()), ("drills", pa.bool_()),
    ("brake_limit_c", pa.float64()), ("tyre_limit_c", pa.float64()),
    ("limits_raised", pa.bool_()),
    ("shoe_max_c", pa.float64()), ("beam_max_c", pa.float64()), ("rim_max_c", pa.float64()),
    ("tyre_avg_max_c", pa.float64()), ("tyre_max_max_c", pa.float64()),
    ("test_time_s", pa.float64()), ("brake_on_t_s", pa.float64()), ("limit_tripped", pa.string()),
    ("limit_trip_after_brake_on_s", pa.float64()),
    ("brake_limit_reached_after_brake_on_s", pa.float64()), ("tyre_limit_reached_after_brake_on_s", pa.float64()),
    ("free_roll_power_w", pa.float64()), ("braking_power_start_w", pa.float64()),
    ("braking_power_end_w", pa.float64()), ("braking_power_drift_w", pa.float64()),
    ("predicted_limit", pa.string()), ("predicted_limit_in_s", pa.float64()), ("prediction_error_s", pa.float64()),
    ("schema_version", pa.int64()), ("checksum", pa.string()),
    *((rows_column(name), pa.int64()) for name in FILES),   # each stream's rows: a reader checks
])
DRIFT_WINDOW_S = 300.0   # the braking power's first and last five minutes of braking, by time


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


def run_row(meta: RunMeta, frames: dict[str, pd.DataFrame], digest: str) -> dict[str, Any]:
    """The key figures of one run, from its run.json and its streams (each in time order)."""
    plc, tcs, thermal, events = (frames[n] for n in ("plc.csv", "thermocouples.csv", "thermal.csv", "events.csv"))
    braking = plc[plc["phase"] == "braking"] if "phase" in plc else plc.iloc[0:0]
    brake_on = float(braking["t_s"].iloc[0]) if len(braking) else None
    power = braking[["t_s", "braking_power_w"]].dropna() if len(braking) else braking
    start = end = None
    if len(power):
        t = power["t_s"]
        start = float(power.loc[t <= t.iloc[0] + DRIFT_WINDOW_S, "braking_power_w"].mean())
        end = float(power.loc[t >= t.iloc[-1] - DRIFT_WINDOW_S, "braking_power_w"].mean())
    tripped, trip_after = None, None
    limits_hit = events[(events["kind"] == "limit") & events["message"].str.startswith("abort:")] \
        if len(events) else events
    if len(limits_hit):
        message = str(limits_hit["message"].iloc[0])
        tripped = "brake" if "brake" in message else "tyre" if "tyre" in message else "other"
        if brake_on is not None:
            trip_after = float(limits_hit["t_s"].iloc[0]) - brake_on
    prediction = meta.prediction_at_brake_on or {}
    predicted_in = _finite(prediction.get("limit_in_s"))
    error = None
    if predicted_in is not None and trip_after is not None and prediction.get("limit") == tripped:
        error = predicted_in - trip_after
    limits, setpoints = meta.limits, meta.setpoints
    brake_limit, tyre_limit = _finite(limits.brake_c), _finite(limits.tyre_c)
    started, aborted = meta.started_by, meta.aborted_by
    return {
        "rig": meta.rig or "unnamed", "run_id": meta.id, "wheel": meta.wheel,
        "braking_power_w": _finite(setpoints.braking_power_w), "source": meta.source,
        "plant": meta.simulated_plant(),
        "outcome": meta.outcome, "reason": meta.abort_reason,
        "started_utc": _timestamp(meta.started_utc), "ended_utc": _timestamp(meta.ended_utc),
        "operator": meta.operator or "",
        "started_by": started and started.name, "started_by_role": started and started.role,
        "aborted_by": aborted and aborted.name, "aborted_by_role": aborted and aborted.role,
        "drills": bool(meta.drills), "brake_limit_c": brake_limit, "tyre_limit_c": tyre_limit,
        "limits_raised": bool(limits.raised),
        "shoe_max_c": _max(tcs, "shoe_c"), "beam_max_c": _max(tcs, "beam_c"), "rim_max_c": _max(thermal, "rim_c"),
        "tyre_avg_max_c": _max(thermal, "tyre_avg_c"), "tyre_max_max_c": _max(thermal, "tyre_max_c"),
        "test_time_s": float(plc["t_s"].iloc[-1]) if len(plc) else None,
        "brake_on_t_s": brake_on, "limit_tripped": tripped, "limit_trip_after_brake_on_s": trip_after,
        "brake_limit_reached_after_brake_on_s": _reached(tcs, "shoe_c", brake_limit, brake_on),
        "tyre_limit_reached_after_brake_on_s": _reached(thermal, "tyre_avg_c", tyre_limit, brake_on),
        "free_roll_power_w": _finite(setpoints.free_roll_power_w), "braking_power_start_w": start,
        "braking_power_end_w": end, "braking_power_drift_w": None if start is None else end - start,
        "predicted_limit": prediction.get("limit"), "predicted_limit_in_s": predicted_in,
        "prediction_error_s": error, "schema_version": int(meta.schema_version or 1), "checksum": digest,
        **{rows_column(name): len(frame) for name, frame in frames.items()},
    }

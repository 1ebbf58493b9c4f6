"""Runs side by side: one channel of each stored run against time since brake-on, on one time grid
thinned on the server, with each run's limit, the model's curve for its wheel and power, and the
key figures of the catalog's runs view (what `rig-daq sql` shows)."""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rig_daq.prediction import expected_for
from rig_daq.record import RunRecord
from rig_daq.schema import FILES, RunMeta

from .catalog import Catalog, QueryError

# channel → (its stream, the runs view's limit column for it, the model's curve of it)
CHANNELS: dict[str, tuple[str, str | None, str | None]] = {
    "shoe_c": ("thermocouples.csv", "brake_limit_c", "shoe_c"),
    "beam_c": ("thermocouples.csv", None, None),
    "rim_c": ("thermal.csv", None, None),
    "tyre_avg_c": ("thermal.csv", "tyre_limit_c", "tyre_avg_c"),
    "tyre_max_c": ("thermal.csv", None, None),
    "braking_power_w": ("plc.csv", None, "braking_power_w"),
}
FIGURES = ("rig", "run_id", "source", "wheel", "braking_power_w", "outcome", "reason", "drills", "started_utc",
           "shoe_max_c", "beam_max_c", "rim_max_c", "tyre_avg_max_c", "tyre_max_max_c", "limit_tripped",
           "limit_trip_after_brake_on_s", "free_roll_power_w", "braking_power_drift_w", "prediction_error_s",
           "brake_limit_c", "tyre_limit_c", "brake_on_t_s")
MAX_RUNS = 20
_ID = re.compile(r"^(?:([A-Za-z0-9_.-]+)/)?([A-Za-z0-9_.:+-]+)$")


def parse_ids(text: str) -> list[tuple[str | None, str]]:
    """``ID1,RIG/ID2,…`` → [(rig or None, run id)]; QueryError for a malformed or too long list."""
    ids = [i.strip() for i in text.split(",") if i.strip()]
    if not ids:
        raise QueryError("no run ids given: compare=ID1,ID2,… (RIG/ID where two rigs have the same id)")
    if len(ids) > MAX_RUNS:
        raise QueryError(f"{len(ids)} runs asked for: at most {MAX_RUNS} are compared at once")
    parsed = []
    for i in ids:
        match = _ID.match(i)
        if match is None:
            raise QueryError(f"{i!r} is not a run id (letters, digits and _ . : + -, as RIG/ID or ID)")
        parsed.append((match.group(1), match.group(2)))
    return parsed


def _channel(record: RunRecord, stream: str, channel: str) -> tuple[np.ndarray, np.ndarray]:
    frame = record.stream(stream, ("t_s", channel))
    return frame["t_s"].to_numpy(dtype=float), frame[channel].to_numpy(dtype=float)


def _on_grid(t: np.ndarray, v: np.ndarray, grid: np.ndarray) -> list[float | None]:
    """The last sample at or before each grid time within the run's span; None outside it."""
    if not len(t):
        return [None] * len(grid)
    index = np.searchsorted(t, grid, side="right") - 1
    inside = (index >= 0) & (grid <= t[-1])
    values = np.where(inside, v[np.clip(index, 0, None)], np.nan)
    return [None if not math.isfinite(x) else round(float(x), 3) for x in values]


def _interpolated(t: np.ndarray, v: np.ndarray, grid: np.ndarray) -> list[float | None]:
    """The model's curve, a smooth one, interpolated on the grid within its span."""
    values = np.interp(grid, t, v, left=np.nan, right=np.nan)
    return [None if not math.isfinite(x) else round(float(x), 2) for x in values]


def _model(meta: RunMeta, channel: str) -> tuple[np.ndarray, np.ndarray] | None:
    power, braking_h = meta.setpoints.braking_power_w, meta.durations_h.braking
    if CHANNELS[channel][2] is None or not power or not braking_h:
        return None
    if channel == "braking_power_w":   # what the test held: the setpoint over the braking time
        return np.array([0.0, braking_h * 3600]), np.array([power, power], dtype=float)
    curve = expected_for(meta)
    return None if curve is None else (np.asarray(curve["t_s"]), np.asarray(curve[channel]))


def compare(roots: Sequence[Path], ids: str, channel: str, points: int = 2000) -> dict[str, Any]:
    """The compare view's data; QueryError for a bad channel or id list. Ids not in the store are
    named in ``missing``; ``grid_s`` is time since each run's brake-on (since its start without one)."""
    if channel not in CHANNELS:
        raise QueryError(f"unknown channel {channel!r}: one of {', '.join(CHANNELS)}")
    wanted = parse_ids(ids)
    with Catalog(roots) as catalog:
        found = catalog.query(f"SELECT {', '.join(FIGURES)}, folder FROM runs WHERE run_id IN "
                              f"({', '.join('?' * len(wanted))})", [w[1] for w in wanted])
    rows = [dict(zip(found.columns, r, strict=True)) for r in found.rows]
    runs, missing = [], []
    for rig, run_id in wanted:
        matches = [r for r in rows if r["run_id"] == run_id and (rig is None or r["rig"] == rig)]
        if not matches:
            missing.append(f"{rig}/{run_id}" if rig else run_id)
            continue
        if len(matches) > 1:
            raise QueryError(f"run {run_id!r} is in the store of several rigs ({', '.join(r['rig'] for r in matches)})"
                             f": name it as RIG/{run_id}")
        runs.append(matches[0])
    stream, limit_key, _ = CHANNELS[channel]
    traces, span = [], [math.inf, -math.inf]
    for row in runs:
        record = RunRecord(Path(row.pop("folder")))
        t, v = _channel(record, stream, channel)
        shift = row["brake_on_t_s"] if row["brake_on_t_s"] is not None else 0.0
        model = _model(record.meta, channel)
        traces.append((t - shift, v, model))
        for times in (t - shift, *(() if model is None else (model[0],))):
            if len(times):
                span = [min(span[0], float(times[0])), max(span[1], float(times[-1]))]
    grid = np.linspace(span[0], span[1], max(2, points)) if traces and span[0] < span[1] else np.array([0.0, 1.0])
    column = FILES[stream].column(channel)
    return {
        "channel": channel, "unit": column.unit, "description": column.description,
        "grid_s": np.round(grid, 1).tolist(),
        "runs": [{**row, "values": _on_grid(t, v, grid),
                  "model": None if model is None else _interpolated(*model, grid),
                  "limit": None if limit_key is None else row[limit_key]}
                 for row, (t, v, model) in zip(runs, traces, strict=True)],
        "missing": missing, "channels": list(CHANNELS),
    }

"""A run's plot series, one row per PLC sample (1 Hz): live from the test, or read back from its files.

Each row holds the latest thermocouple and camera values at that second (what the rig had then);
a view thins the rows to at most N (every k-th, the last one always kept) so a page draws an 8 h
run from a few thousand points.
"""

from __future__ import annotations

import math
from array import array
from pathlib import Path
from typing import Any

import numpy as np

THERMOCOUPLE_SERIES = ("shoe_c", "beam_c", "bolt_c")   # every thermocouple the run records
CAMERA_SERIES = ("rim_c", "tyre_avg_c", "tyre_max_c")
PLC_SERIES = ("braking_power_w", "driving_power_w", "speed_kmh", "axle_force_n")
SERIES = ("t_s", *THERMOCOUPLE_SERIES, *CAMERA_SERIES, *PLC_SERIES)
NAN = math.nan


def stride(n: int, points: int) -> np.ndarray:
    """Row indices that keep at most ``points`` of ``n`` rows, evenly, the last one included."""
    if n <= points or points <= 1:
        return np.arange(n) if points > 1 or n <= 1 else np.array([n - 1])
    step = math.ceil(n / (points - 1))
    index = np.arange(0, n, step)
    return index if index[-1] == n - 1 else np.append(index, n - 1)


def _columns(table: dict[str, Any], points: int) -> dict[str, list]:
    index = stride(len(table["t_s"]), points)
    return {name: np.round(np.asarray(table[name], dtype=float)[index], 3).tolist() for name in SERIES}


class History:
    """Fed with the test's live items (the Broadcaster's ``publish``)."""

    def __init__(self) -> None:
        self.table = {name: array("d") for name in SERIES}
        self._held = dict.fromkeys(THERMOCOUPLE_SERIES + CAMERA_SERIES, NAN)
        self.phases: list[dict[str, Any]] = []
        self.events: list[dict[str, Any]] = []
        self.prediction: dict[str, Any] | None = None

    def add(self, kind: str, data: dict[str, Any]) -> None:
        if kind == "thermocouples":
            for name in THERMOCOUPLE_SERIES:
                value = data.get(name)
                self._held[name] = NAN if value is None else value
        elif kind == "thermal":
            for name in CAMERA_SERIES:
                value = data.get(name)
                self._held[name] = NAN if value is None else value
        elif kind == "plc":
            table = self.table
            table["t_s"].append(data["t_s"])
            for name, value in self._held.items():
                table[name].append(value)
            for name in PLC_SERIES:
                value = data.get(name)
                table[name].append(NAN if value is None else value)
        elif kind == "phase":
            self.phases.append(data)
        elif kind == "event":
            self.events.append(data)
        elif kind == "prediction":
            self.prediction = data

    def view(self, points: int) -> dict[str, Any]:
        return {"series": _columns(self.table, points), "phases": list(self.phases), "events": list(self.events),
                "prediction": self.prediction}


def from_run_folder(folder: Path, points: int) -> dict[str, Any]:
    """The same view, from a run's CSV files (a finished run, or one read back after the service restarted)."""
    import pandas as pd

    from rig_daq.record import RunRecord

    record = RunRecord(folder)

    def read(name: str, columns: tuple[str, ...]) -> pd.DataFrame:
        try:
            frame = record.stream(name, columns)   # the schema's columns and dtypes, in time order
        except FileNotFoundError:   # not written yet; a damaged file is the RunFolderError it raises (422)
            frame = pd.DataFrame()
        return frame.reindex(columns=list(columns))   # a column the file lacks: empty, not an error

    rows = read("plc.csv", ("t_s", *PLC_SERIES)).astype(float)
    for name, cols in (("thermocouples.csv", THERMOCOUPLE_SERIES), ("thermal.csv", CAMERA_SERIES)):
        # each PLC second with the latest reading at or before it, as History holds them live
        rows = pd.merge_asof(rows, read(name, ("t_s", *cols)).astype(float), on="t_s", direction="backward")
    table = {name: rows[name].to_numpy(dtype=float) for name in SERIES}
    events = read("events.csv", ("t_s", "kind", "message"))
    phases = [{"t_s": float(r.t_s), "phase": r.message} for r in events.itertuples() if r.kind == "phase"]
    others = [{"t_s": float(r.t_s), "kind": r.kind, "message": r.message}
              for r in events.itertuples() if r.kind != "phase"]
    return {"series": _columns(table, points), "phases": phases, "events": others, "prediction": None}

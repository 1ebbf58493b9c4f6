"""The test report's words, in the order of a test lab's report: what was tested, the procedure
and its limits, the conditions, the instruments, the results, the verdict, remarks and the sign-off.
Each block is a list of lines from run.json, the run's key figures (rig_daq.figures) and its streams."""

from __future__ import annotations

import textwrap
from typing import Any

import numpy as np
import pandas as pd

from rig_daq import __version__
from rig_daq.schema import FILES, RunMeta
from rig_daq.timeaxis import hmmss

SIMULATED = "SIMULATED — not a test of a wheel"
WIDTH = 112   # characters a line of the report's text pages holds
_INSTRUMENTS = (   # (what, the run folder's file whose columns it gives)
    ("Thermocouples", "thermocouples.csv"), ("Thermal camera", "thermal.csv"), ("Load cell", "loadcell.csv"),
    ("PLC", "plc.csv"))


def f(value: Any, unit: str = "", digits: int = 1) -> str:
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "—"
    if isinstance(value, int | float) and not isinstance(value, bool):
        return f"{value:.{digits}f} {unit}".strip()
    return str(value)


def duration(seconds: float | None) -> str:
    return "—" if seconds is None or not np.isfinite(seconds) else hmmss(seconds)


def simulated(meta: RunMeta) -> bool:
    """A run no wheel was tested in: the simulator's, or synthesised from a model."""
    return meta.source in ("simulated", "synthetic")


def report_number(meta: RunMeta) -> str:
    return f"TR-{meta.rig or 'unnamed'}-{meta.id}"


def verdict(meta: RunMeta, row: dict[str, Any]) -> str:
    """What the outcome means, in one sentence."""
    d = meta.durations_h
    if meta.outcome == "completed":
        return (f"Completed the protocol: {f(d.free_roll, 'h', 2)} free roll and {f(d.braking, 'h', 2)} braking at "
                f"{f(meta.setpoints.braking_power_w, 'W', 0)}, no limit reached.")
    if meta.outcome == "imported":
        return ("Imported from the old rig's logs: the data as it logged them; the old rig recorded no outcome of "
                "the protocol (run.json's imported lists the original files and their sha256).")
    if meta.outcome == "interrupted":
        return "Interrupted: the service or the machine stopped during the test; the record ends there."
    at = f" at {duration(meta.abort_t_s)} test time" if meta.abort_t_s is not None else ""
    if row.get("limit_tripped"):
        after = row.get("limit_trip_after_brake_on_s")
        return (f"Stopped by the {row['limit_tripped']} limit {duration(after)} after brake-on{at}: "
                f"{meta.abort_reason}.")
    if meta.aborted_by is not None:
        return f"Aborted by a person, {meta.aborted_by.label}{at}."
    if (meta.abort_reason or "").startswith("check failed"):
        return f"Not started: a start-up check failed ({meta.abort_reason})."
    return f"Aborted{at}: {meta.abort_reason or 'no reason recorded'}."


def title_block(meta: RunMeta, issued_utc: str) -> list[str]:
    return [f"Laboratory       {meta.lab or '— ([rig] lab in rig.toml names it)'}",
            f"Report number    {report_number(meta)}",
            f"Rig              {meta.rig or 'unnamed'}    source of the data: {meta.source}",
            f"Issued (UTC)     {issued_utc}    by rig-daq {__version__}",
            f"Run              {meta.id}"]


def test_item(meta: RunMeta) -> list[str]:
    return ["TEST ITEM",
            f"  Wheel            {meta.wheel}",
            f"  Serial/specimen  {meta.specimen or '— (not given at the start)'}",
            f"  Operator         {meta.operator or '—'};  started by "
            f"{meta.started_by.label if meta.started_by else '—'}"]


def procedure(meta: RunMeta) -> list[str]:
    sp, d, lim = meta.setpoints, meta.durations_h, meta.limits
    lines = ["PROCEDURE AND LIMITS",
             "  Alpine braking (docs/spec.md §2): start-up checks; axle load and speed; free roll; braking at a",
             "  constant driving power (the free roll's losses + the braking power asked for); the safe stop.",
             f"  Axle load {f(sp.axle_force_n, 'N', 0)}, speed {f(sp.speed_kmh, 'km/h')}, free roll "
             f"{f(d.free_roll, 'h', 2)}, braking {f(d.braking, 'h', 2)} at {f(sp.braking_power_w, 'W', 0)}",
             f"  Driving power held while braking: {f(sp.driving_power_setpoint_w, 'W', 1)} (free-roll losses "
             f"{f(sp.free_roll_power_w, 'W', 1)} found at the end of the free roll)",
             f"  Limits: brake (shoe) {f(lim.brake_c, '°C')}, tyre (L1 average) {f(lim.tyre_c, '°C')}"
             + (f";  RAISED above the protocol's: {lim.override}" if lim.raised else "")]
    if meta.plan:
        lines.append(f"  Test plan {meta.plan.get('name')}: cell {meta.plan.get('cell')} of {meta.plan.get('cells')}")
    return lines


def clocks(meta: RunMeta, test_time_s: float | None) -> list[str]:
    """Start and end on the wall clock, and what a simulated clock means beside the test's hours."""
    lines = [f"  Start, end (UTC, wall clock)  {meta.started_utc or '—'}  →  {meta.ended_utc or '—'}"]
    if meta.clock == "simulated" and meta.started_utc and meta.ended_utc and test_time_s:
        wall = (pd.Timestamp(meta.ended_utc) - pd.Timestamp(meta.started_utc)).total_seconds()
        lines.append(f"  The simulator's clock: {duration(test_time_s)} of test time ran in {wall:.0f} s of wall "
                     f"time (×{test_time_s / max(wall, 1e-9):.0f}); every time below is test time.")
    else:
        lines.append("  Every time below is test time (h:mm:ss since the start of the run).")
    return lines


def conditions(meta: RunMeta, tcs: pd.DataFrame, test_time_s: float | None) -> list[str]:
    junction = tcs["cold_junction_c"].dropna() if "cold_junction_c" in tcs else pd.Series(dtype=float)
    start = meta.ambient_c if meta.ambient_c is not None else (float(junction.iloc[0]) if len(junction) else None)
    end = float(junction.iloc[-1]) if len(junction) else None
    drift = None if start is None or end is None else end - start
    lines = ["CONDITIONS", *clocks(meta, test_time_s),
             f"  Ambient (the cold junction): start {f(start, '°C')}, end {f(end, '°C')}, drift "
             f"{'—' if drift is None else f'{drift:+.1f} °C'}"
             + (f"; range {junction.min():.1f}–{junction.max():.1f} °C" if len(junction) else "")]
    if meta.warm_start:
        w = meta.warm_start
        lines.append(f"  WARM START: the {w.get('channel')} {f(w.get('above_ambient_c'), '°C')} above ambient; "
                     f"reason: {w.get('reason')}")
    return lines


def instruments(meta: RunMeta) -> list[str]:
    lines = ["INSTRUMENTS (each channel and where its value comes from)"]
    for what, name in _INSTRUMENTS:
        origins = dict.fromkeys(c.origin for c in FILES[name].columns if c.unit and c.name not in ("t_s",))
        text = textwrap.wrap(f"{name}: {'; '.join(origins) or '—'}", WIDTH - 19)
        lines += [f"  {what if i == 0 else '':<16} {part}" for i, part in enumerate(text)]
    camera = meta.camera or {}
    emissivity = f(camera["emissivity"], digits=2) if camera.get("emissivity") else "each export's own"
    reflected = f(camera["reflected_c"], "°C") if camera.get("reflected_c") is not None else "each export's own"
    lines += [f"  Camera settings  emissivity {emissivity}, reflected temperature {reflected}",
              f"                   L1 {camera.get('line_l1', '—')}, A1 {camera.get('region_a1', '—')}, "
              f"A2 {camera.get('region_a2', '—')} (pixels)"]
    recorded = meta.calibration or {}
    if not recorded:
        lines.append("  Calibration      none recorded (rig.toml's [calibration] gave none at the start)")
    started = pd.Timestamp(meta.started_utc).date() if meta.started_utc else None
    for i, (name, c) in enumerate(recorded.items()):
        late = started is not None and c.get("due") and c["due"] < started.isoformat()
        lines.append(f"  {'Calibration' if i == 0 else '':<16} {name:<9} certificate {c.get('reference')}, next due "
                     f"{c.get('due')}" + ("  — PAST DUE at the test's start" if late else ""))
    return lines


def results(meta: RunMeta, row: dict[str, Any]) -> list[str]:
    losses = meta.free_roll_losses or {}
    lines = ["RESULTS",
             "  quantity                                   value",
             f"  shoe maximum                               {f(row['shoe_max_c'], '°C')}",
             f"  beam maximum                               {f(row['beam_max_c'], '°C')}",
             f"  rim maximum (A2)                           {f(row['rim_max_c'], '°C')}",
             f"  tyre average maximum (L1)                  {f(row['tyre_avg_max_c'], '°C')}",
             f"  tyre maximum maximum (A1)                  {f(row['tyre_max_max_c'], '°C')}",
             f"  braking power, first 5 min of braking      {f(row['braking_power_start_w'], 'W', 0)}",
             f"  braking power, last 5 min of braking       {f(row['braking_power_end_w'], 'W', 0)}",
             f"  braking power drift                        {f(row['braking_power_drift_w'], 'W', 0)}",
             f"  free-roll losses at the end of the free roll {f(meta.setpoints.free_roll_power_w, 'W', 1)}",
             f"  free-roll losses' change with the tyre     {f(losses.get('w_per_tyre_c'), 'W per °C of tyre', 2)} "
             f"(from {f(losses.get('reference_tyre_c'), '°C')}, {losses.get('samples', '—')} samples)",
             f"  limit reached                              {row['limit_tripped'] or 'none'}"
             + (f", {duration(row['limit_trip_after_brake_on_s'])} after brake-on" if row["limit_tripped"] else "")]
    predicted = meta.prediction_at_brake_on
    lines += ["", "  The thermal model at brake-on (an estimate, not a safety function) beside what happened:"]
    if not predicted:
        lines.append("    none recorded (the run did not reach braking, or its model was not known)")
    else:
        said = "no limit within the braking time" if predicted.get("limit") is None else \
            f"the {predicted['limit']} limit after {duration(predicted.get('limit_in_s'))} of braking"
        happened = "no limit was reached" if row["limit_tripped"] is None else \
            f"the {row['limit_tripped']} limit after {duration(row['limit_trip_after_brake_on_s'])} of braking"
        lines += [f"    expected   {said}", f"    happened   {happened}"]
        if row["prediction_error_s"] is not None:
            lines.append(f"    error      {row['prediction_error_s'] / 60:+.1f} min (expected − happened)")
    return lines


def remarks(meta: RunMeta) -> list[str]:
    lines = ["REMARKS"]
    if simulated(meta):
        lines.append(f"  {SIMULATED}: the data come from the {meta.source} plant, not from the rig.")
    if meta.drills:
        lines.append(f"  Fault drills asked for: {', '.join(meta.drills)}")
    if meta.notes:
        lines += [f"  {line}" for line in meta.notes.splitlines()[:8]]
    if len(lines) == 1:
        lines.append("  none")
    return lines


def sign_off(meta: RunMeta) -> list[str]:
    blank = "_" * 22
    lines = ["SIGN-OFF", "                 name                     date          signature"]
    for role, name in (("Tested by", meta.operator), ("Checked by", ""), ("Approved by", "")):
        lines += ["", f"  {role:<14} {(name or blank):<24} {'_' * 12}  {'_' * 26}"]
    return lines

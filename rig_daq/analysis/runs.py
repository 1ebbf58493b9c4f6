"""Read run folders: the braking phase, aligned to brake-on, on the 30 s grid of spec §4."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from rig_daq.record import RunNotReadable, RunRecord, read_meta
from rig_daq.schema import RunMeta
from rig_daq.thermal import DEFAULT_AMBIENT_C

GRID_S = 30.0
COMPONENTS = ("beam", "shoe", "rim", "tyre")
FITTED_COLUMNS = {"beam_c", "shoe_c", "rim_c", "tyre_avg_c", "tyre_max_c"}   # what the fit reads of a run


class AnalysisError(ValueError):
    """Input the analysis cannot use; nothing was written."""


@dataclass(frozen=True)
class BrakingRun:
    """One run's braking phase from brake-on: measured values as logged (beam at the hot end)."""

    run_id: str
    wheel: str
    requested_w: float
    t_s: np.ndarray            # 0, 30, 60, … s after brake-on
    measured: dict[str, np.ndarray]   # beam, shoe (thermocouples), rim (A2), tyre (L1), tyre_max (A1)
    power_w: np.ndarray        # braking power held over each interval
    ambient_c: float
    stopped_by: str = ""       # the drill that stopped it (its data sound): fitted up to the stop
    plant: str = ""            # the simulator's plant that made it (lumped, physical); "" for a rig's run


def _interp(frame: pd.DataFrame, column: str, t: np.ndarray, what: str) -> np.ndarray:
    data = frame[["t_s", column]].dropna()
    if len(data) < 2:
        raise AnalysisError(f"{what}: no {column} values in the braking phase")
    return np.interp(t, data["t_s"].to_numpy(), data[column].to_numpy())


def load_run(folder: str | Path, warm_starts: bool = False) -> BrakingRun:
    """One run's braking phase; AnalysisError for a run that cannot be fitted, or that started warm
    (run.json's warm_start: the model starts from ambient) unless ``warm_starts``."""
    folder = Path(folder)
    record = RunRecord.find(folder)
    if record is None:
        raise AnalysisError(f"{folder} is not a run folder (no readable run.json)")
    meta = record.meta
    warm = meta.warm_start
    if warm and not warm_starts:
        raise AnalysisError(f"{folder}: started warm, the {warm.get('channel')} {warm.get('above_ambient_c')} °C "
                            f"above ambient ({warm.get('reason')}); the model starts from ambient "
                            "(--include-warm-starts fits it)")
    spoiled = spoiled_by(meta)
    if spoiled:
        d = spoiled[0]
        raise AnalysisError(f"{folder}: the drill {d.get('fault')} at {d.get('t_s')} s made its "
                            f"{', '.join(d['spoils'])} wrong from then on (a sensor drill): its data are not a wheel's")
    try:
        plc = record.stream("plc.csv", ("t_s", "phase", "braking_power_w", "driving_power_w"))
        tcs = record.stream("thermocouples.csv", ("t_s", "beam_c", "shoe_c"))
        thermal = record.stream("thermal.csv", ("t_s", "rim_c", "tyre_avg_c", "tyre_max_c"))
    except (OSError, RunNotReadable, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise AnalysisError(f"{folder}: unreadable data file ({exc})") from None
    braking = plc[plc["phase"] == "braking"]
    if braking.empty:
        raise AnalysisError(f"{folder}: the run has no braking phase")
    start, end = float(braking["t_s"].iloc[0]), float(braking["t_s"].iloc[-1])
    if end - start < 10 * GRID_S:
        raise AnalysisError(f"{folder}: the braking phase lasts only {end - start:.0f} s")
    grid = np.arange(0.0, end - start + 1e-9, GRID_S)
    absolute = grid + start
    window = lambda frame: frame[(frame["t_s"] >= start - GRID_S) & (frame["t_s"] <= end + GRID_S)]  # noqa: E731
    tcs, thermal = window(tcs), window(thermal)
    measured = {
        "beam": _interp(tcs, "beam_c", absolute, str(folder)),
        "shoe": _interp(tcs, "shoe_c", absolute, str(folder)),
        "rim": _interp(thermal, "rim_c", absolute, str(folder)),
        "tyre": _interp(thermal, "tyre_avg_c", absolute, str(folder)),
        "tyre_max": _interp(thermal, "tyre_max_c", absolute, str(folder)),
    }
    power = braking[["t_s", "braking_power_w"]].dropna()
    requested = float(meta.setpoints.braking_power_w or 0.0)
    if len(power) >= 2:
        # mean over each 30 s interval of what was logged (held over the interval, as the model takes it)
        edges = np.append(absolute, absolute[-1] + GRID_S)
        sums = np.histogram(power["t_s"], bins=edges, weights=power["braking_power_w"])[0]
        counts = np.histogram(power["t_s"], bins=edges)[0]
        power_w = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
        power_w = pd.Series(power_w).ffill().bfill().to_numpy()
    else:
        power_w = np.full(grid.size, requested)
    ambient = meta.ambient_c
    drills = ", ".join(f"{d.get('fault')} at {d.get('t_s')} s" for d in meta.drills_fired or ())
    return BrakingRun(record.id, meta.wheel, requested, grid, measured, power_w,
                      float(ambient) if ambient is not None else DEFAULT_AMBIENT_C,
                      drills if drills and meta.outcome == "aborted" else "", meta.simulated_plant() or "")


def spoiled_by(meta: RunMeta) -> list[dict]:
    """The drills fired in the run that made a column the fit reads wrong (run.json's drills_fired)."""
    return [d for d in meta.drills_fired or () if set(d.get("spoils") or ()) & FITTED_COLUMNS]


def check_selection(folders: list[str | Path], warm_starts: bool = False) -> None:
    """From run.json alone, before any cluster starts: AnalysisError in one line when the selection
    leaves nothing to fit (once the warm starts and the runs a sensor drill spoiled are left out, as
    load_run leaves them out)."""
    wheels, left = set(), []
    for folder in folders:
        meta = read_meta(Path(folder))
        if meta is None:
            left.append(f"{folder}: no readable run.json")
        elif meta.warm_start and not warm_starts:
            left.append(f"{meta.id}: started warm")
        elif spoiled_by(meta):
            left.append(f"{meta.id}: a sensor drill spoiled its data")
        else:
            wheels.add(meta.wheel)
    if not wheels:
        raise AnalysisError("no run can be fitted: " + "; ".join(left))


def left_out_words(skipped: dict[str, str]) -> str:
    """A run left out and why, the run named once."""
    run, reason = skipped["run"], skipped["reason"]
    return reason if reason.startswith(run) else f"{run}: {reason}"


def load_runs(folders: list[str | Path], warm_starts: bool = False) -> tuple[list[BrakingRun], list[dict[str, str]]]:
    """The runs that can be fitted, and each one left out with its reason (a drill run whose braking
    lasted a minute, a run that never braked, a warm start unless ``warm_starts``, an unreadable
    file); AnalysisError when none is left."""
    runs, skipped = [], []
    for folder in folders:
        try:
            runs.append(load_run(folder, warm_starts))
        except AnalysisError as exc:
            inside = list(Path(folder).glob("*/run.json")) if Path(folder).is_dir() else []
            hint = f"; it holds {len(inside)} run folders: pass them ({folder}/*)" if inside else ""
            reason = str(exc).removeprefix(f"{folder}: ")   # the run is named beside it: once
            skipped.append({"run": str(folder), "reason": f"{reason}{hint}"})
    if not runs:
        raise AnalysisError("no run can be fitted: " + "; ".join(left_out_words(s) for s in skipped))
    return runs, skipped


@dataclass(frozen=True)
class WheelData:
    """Power-averaged curves of one wheel (spec §4.2) over one braking length, and the runs behind them."""

    wheel: str
    t_s: np.ndarray
    measured: dict[str, np.ndarray]
    power_w: np.ndarray
    ambient_c: float
    runs: tuple[BrakingRun, ...]


def power_average(runs: list[BrakingRun]) -> dict[str, WheelData]:
    """Group by wheel and braking length; average each component and the power over a group's runs
    (linear premise). Runs of one wheel but another length are a curve of their own, each fitted
    over its whole length ("dual-steel, 4 h"), not cut to the shortest run."""
    groups: dict[tuple[str, int], list[BrakingRun]] = {}
    for run in runs:
        groups.setdefault((run.wheel, run.t_s.size), []).append(run)
    lengths = Counter(wheel for wheel, _ in groups)   # how many braking lengths each wheel has
    out = {}
    for (wheel, n), group in sorted(groups.items()):
        key = wheel if lengths[wheel] == 1 else f"{wheel}, {(n - 1) * GRID_S / 3600:.3g} h"
        measured = {k: np.mean([r.measured[k] for r in group], axis=0) for k in group[0].measured}
        out[key] = WheelData(wheel, group[0].t_s, measured, np.mean([r.power_w for r in group], axis=0),
                             float(np.mean([r.ambient_c for r in group])), tuple(group))
    return out

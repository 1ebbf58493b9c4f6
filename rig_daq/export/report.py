"""The test report: the one PDF a lab signs and sends. Its identity (with the sha256 of every file),
setpoints and limits, outcome, phases, the temperatures against the limits and the model, the
braking power and its drift, the free-roll losses, the events, the camera's last image with
L1/A1/A2, and the prediction at brake-on against what happened.

matplotlib's PdfPages makes it (plots and text pages alike, TrueType fonts so that the text can be
extracted and searched): one library for the plots and the document, no layout engine of our own.
"""

from __future__ import annotations

import hashlib
import io
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rig_daq import __version__
from rig_daq.figures import run_row
from rig_daq.live_history import stride
from rig_daq.prediction import expected_for
from rig_daq.schema import FILES, RunMeta, labels
from rig_daq.store.twins import checksum
from rig_daq.timeaxis import hmmss, hour_axis

from .archive import archived
from .common import finished_run, write_into_place

A4 = (8.27, 11.69)
LINES_PER_PAGE = 72
PLOT_POINTS = 4000   # a series' points in the PDF (every k-th sample, the last kept): a small file, the same picture
MONO = {"family": "monospace", "size": 7.5}


def sha256(path: Path) -> str:
    with path.open("rb") as handle:
        return hashlib.file_digest(handle, "sha256").hexdigest()


def _f(value: Any, unit: str = "", digits: int = 1) -> str:
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "—"
    if isinstance(value, int | float) and not isinstance(value, bool):
        return f"{value:.{digits}f} {unit}".strip()
    return str(value)


def _duration(seconds: float | None) -> str:
    return "—" if seconds is None or not np.isfinite(seconds) else hmmss(seconds)


def phases(events: pd.DataFrame, end_t_s: float) -> list[tuple[str, float, float]]:
    """(phase, start t_s, length s) from events.csv's phase rows."""
    rows = events[events["kind"] == "phase"][["t_s", "message"]].to_numpy().tolist()
    return [(str(name), float(t), float((rows[i + 1][0] if i + 1 < len(rows) else end_t_s) - t))
            for i, (t, name) in enumerate(rows)]


def identity_lines(meta: RunMeta, row: dict[str, Any], spans: list[tuple[str, float, float]]) -> list[str]:
    sp, lim = meta.setpoints, meta.limits
    lines = [f"Run              {meta.id}",
             f"Rig              {meta.rig or 'unnamed'}   (source: {meta.source})",
             f"Wheel            {meta.wheel}",
             f"Braking power    {_f(sp.braking_power_w, 'W', 0)}",
             f"Operator         {meta.operator or '—'}   started by "
             f"{meta.started_by.label if meta.started_by else '—'}"
             + (f"   aborted by {meta.aborted_by.label}" if meta.aborted_by else ""),
             f"Start (UTC)      {meta.started_utc or '—'}",
             f"End (UTC)        {meta.ended_utc or '—'}",
             f"Software         rig-daq {meta.software_version or '—'} (run), {__version__} (this report); "
             f"schema {meta.schema_version}",
             "", f"OUTCOME          {meta.outcome}" + (f": {meta.abort_reason}" if meta.abort_reason else ""),
             f"Stopped at       {_duration(meta.abort_t_s)} test time" if meta.abort_t_s is not None else "", "",
             "Setpoints", f"  speed           {_f(sp.speed_kmh, 'km/h')}",
             f"  axle force      {_f(sp.axle_force_n, 'N', 0)}",
             f"  braking power   {_f(sp.braking_power_w, 'W', 0)}",
             f"  free-roll power {_f(sp.free_roll_power_w, 'W', 1)} (found at the end of the free roll)",
             f"  driving power   {_f(sp.driving_power_setpoint_w, 'W', 1)} (held while braking)",
             "Limits", f"  brake (shoe)    {_f(lim.brake_c, '°C')}",
             f"  tyre (L1 avg)   {_f(lim.tyre_c, '°C')}" + (f"   RAISED: {lim.override}" if lim.raised else ""),
             "", "Phases (test time h:mm:ss, length)"]
    lines += [f"  {name:<12} from {_duration(t)}  for {_duration(length)}" for name, t, length in spans]
    lines += ["", "Key figures",
              f"  maxima          shoe {_f(row['shoe_max_c'], '°C')} · beam {_f(row['beam_max_c'], '°C')} · "
              f"rim {_f(row['rim_max_c'], '°C')} · tyre avg {_f(row['tyre_avg_max_c'], '°C')} · "
              f"tyre max {_f(row['tyre_max_max_c'], '°C')}",
              f"  braking power   start {_f(row['braking_power_start_w'], 'W')} · end "
              f"{_f(row['braking_power_end_w'], 'W')} · drift {_f(row['braking_power_drift_w'], 'W')} "
              "(first and last 5 min of braking)"]
    losses = meta.free_roll_losses or {}
    lines += [f"  free-roll losses {_f(sp.free_roll_power_w, 'W')} at the end of the free roll; "
              f"{_f(losses.get('w_per_tyre_c'), 'W/°C', 2)} per °C of tyre from "
              f"{_f(losses.get('reference_tyre_c'), '°C')} ({losses.get('samples', '—')} samples)"]
    predicted = meta.prediction_at_brake_on
    lines += ["", "Prediction at brake-on (the thermal model: an estimate, not a safety function)"]
    if not predicted:
        lines.append("  none recorded (the run did not reach braking, or its model was not known)")
    else:
        said = "no limit within the braking time" if predicted.get("limit") is None else \
            f"the {predicted['limit']} limit after {_duration(predicted.get('limit_in_s'))} of braking"
        happened = "no limit was reached" if row["limit_tripped"] is None else \
            f"the {row['limit_tripped']} limit after {_duration(row['limit_trip_after_brake_on_s'])} of braking"
        lines += [f"  expected        {said}", f"  happened        {happened}"]
        if row["prediction_error_s"] is not None:
            lines.append(f"  error           {row['prediction_error_s'] / 60:+.1f} min (expected − happened)")
    return lines


def _text_page(pdf: Any, title: str, lines: list[str], first: bool = False) -> None:
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=A4)
    fig.text(0.06, 0.965, title, fontsize=13 if first else 11, weight="bold")
    for i, line in enumerate(lines):
        fig.text(0.06, 0.935 - i * 0.0125, line, fontdict=MONO)
    pdf.savefig(fig)
    plt.close(fig)


def _text_pages(pdf: Any, title: str, lines: list[str]) -> None:
    for start in range(0, max(len(lines), 1), LINES_PER_PAGE):
        _text_page(pdf, title + (" (continued)" if start else ""), lines[start:start + LINES_PER_PAGE])


def _plot_page(pdf: Any, meta: RunMeta, frames: dict[str, pd.DataFrame], row: dict[str, Any]) -> None:
    import matplotlib.pyplot as plt

    tcs, thermal, plc = (frames[n].iloc[stride(len(frames[n]), PLOT_POINTS)]
                         for n in ("thermocouples.csv", "thermal.csv", "plc.csv"))
    limits = meta.limits
    fig, (top, bottom) = plt.subplots(2, 1, figsize=A4, height_ratios=[3, 2], sharex=True)
    shown = labels()
    for frame, column, colour in ((tcs, "shoe_c", "#d1495b"), (tcs, "beam_c", "#edae49"),
                                  (thermal, "rim_c", "#00798c"), (thermal, "tyre_avg_c", "#30638e"),
                                  (thermal, "tyre_max_c", "#7a9cc6")):
        if column in frame and frame[column].notna().any():
            top.plot(frame["t_s"], frame[column], label=shown[column], color=colour, lw=1)
    for limit, label, colour in ((limits.brake_c, "brake limit", "#d1495b"), (limits.tyre_c, "tyre limit", "#30638e")):
        if limit is not None:
            top.axhline(limit, color=colour, ls=":", lw=1)
            top.annotate(f"{label} {limit:g} °C", (0.01, limit), xycoords=("axes fraction", "data"),
                         color=colour, fontsize=8, va="bottom")
    brake_on = row["brake_on_t_s"]
    curve = expected_for(meta) if brake_on is not None else None
    if curve is not None:
        t = np.asarray(curve["t_s"]) + brake_on
        top.plot(t, curve["shoe_c"], color="#d1495b", ls="--", lw=1, label=f"{shown['shoe_c']} (model)")
        top.plot(t, curve["tyre_avg_c"], color="#30638e", ls="--", lw=1, label=f"{shown['tyre_avg_c']} (model)")
    top.set_ylabel("°C")
    top.set_title(f"Temperatures of run {meta.id}", fontsize=10)
    top.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0, 0.93))
    top.grid(alpha=0.3)
    braking = plc[plc["phase"] == "braking"]
    bottom.plot(braking["t_s"], braking["braking_power_w"], color="#555", lw=0.8, label="braking power")
    if "free_roll_power_w" in plc and plc["free_roll_power_w"].notna().any():
        bottom.plot(plc["t_s"], plc["free_roll_power_w"], color="#1a7f37", lw=0.8, label="free-roll losses now")
    if row["braking_power_start_w"] is not None:
        bottom.axhline(row["braking_power_start_w"], color="#888", ls="--", lw=0.8)
        bottom.set_title(f"Braking power: start {row['braking_power_start_w']:.0f} W, end "
                         f"{row['braking_power_end_w']:.0f} W, drift {row['braking_power_drift_w']:+.0f} W",
                         fontsize=10)
    bottom.set_ylabel("W")
    bottom.legend(fontsize=7, loc="lower right")
    bottom.grid(alpha=0.3)
    hour_axis(bottom, float(plc["t_s"].max()) if len(plc) else 3600.0)
    bottom.set_xlabel("test time (h:mm)")
    fig.tight_layout()
    pdf.savefig(fig)
    plt.close(fig)


def _camera_page(pdf: Any, folder: Path, meta: RunMeta, thermal: pd.DataFrame) -> str:
    """The last image the run kept, with L1/A1/A2 drawn; what was shown, in words."""
    import matplotlib.pyplot as plt

    from drivers.camera.flir import CameraFileError, read_export
    from drivers.camera.regions import TyreGeometry, draw_geometry

    kept = [f for f in thermal["file"].dropna().astype(str) if f and (folder / f).is_file()] if len(thermal) else []
    if not kept:
        return "no camera image was kept in this run folder"
    camera = meta.camera or {}
    try:
        image = read_export(folder / kept[-1], camera.get("emissivity"), camera.get("reflected_c"))
    except CameraFileError as exc:
        return f"the last image could not be read: {exc}"
    fig, ax = plt.subplots(figsize=A4)
    try:
        geometry = TyreGeometry.from_json(camera)
        geometry.check(image.celsius.shape, kept[-1])
        shown, said = draw_geometry(ax, image.celsius, geometry), f"{kept[-1]} with L1/A1/A2"
    except (KeyError, TypeError, ValueError) as exc:
        shown = ax.imshow(image.celsius, cmap="inferno")
        ax.set_axis_off()
        said = f"{kept[-1]} without L1/A1/A2 (run.json's camera geometry: {exc or 'not recorded'})"
    fig.colorbar(shown, ax=ax, label="°C", shrink=0.5)
    ax.set_title(f"The camera's last image: {said}", fontsize=9)
    pdf.savefig(fig)
    plt.close(fig)
    return said


def write_report(folder: str | Path, out: str | Path) -> Path:
    """The PDF report of the finished run ``folder`` at ``out``; ExportError for a folder that is not one."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.backends.backend_pdf import PdfPages

    record = finished_run(folder)
    folder, meta = record.path, record.meta
    frames = {name: record.stream(name) for name in FILES}
    row = run_row(meta, frames, checksum(folder))
    events = frames["events.csv"]
    end = max([float(f["t_s"].max()) for f in frames.values() if len(f)] or [0.0])
    spans = phases(events, end)
    files = [(p.relative_to(folder).as_posix(), p.stat().st_size, sha256(p)) for p in archived(folder)]

    def write(tmp: Path) -> None:
        # made in memory (a few hundred kB), then written in one go: a full disk is one clean OSError,
        # not a PDF writer failing half-way through its own close
        made = io.BytesIO()
        with matplotlib.rc_context({"pdf.fonttype": 42}), PdfPages(made, metadata={
                "Title": f"rig-daq test report {meta.id}", "Author": meta.operator,
                "Subject": f"{meta.wheel} at {meta.setpoints.braking_power_w} W",
                "Keywords": f"{meta.rig} {meta.outcome}", "Creator": f"rig-daq {__version__}"}) as pdf:
            _text_page(pdf, f"Brake test report — {meta.id}", identity_lines(meta, row, spans), first=True)
            _plot_page(pdf, meta, frames, row)
            camera = _camera_page(pdf, folder, meta, frames["thermal.csv"])
            lines = [f"{_duration(r.t_s)}  {r.kind:<8} {r.message}" for r in events.itertuples()]
            _text_pages(pdf, f"Events ({len(events)}, test time h:mm:ss)", lines)
            listing = [f"camera: {camera}", f"data checksum (the catalog's): {row['checksum']}", "",
                       "sha256 of every file                                              bytes  file"]
            listing += [f"{digest}  {size:>10}  {name}" for name, size, digest in files]
            _text_pages(pdf, f"Files of run {meta.id} ({len(files)})", listing)
        tmp.write_bytes(made.getvalue())

    return write_into_place(Path(out), write)

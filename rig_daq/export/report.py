"""The test report: the one PDF a lab signs and sends, in the shape of a test lab's report — a title
block and "page n of N" on every page; the test item, the procedure and its limits, the conditions,
the instruments, the results, the verdict, remarks and the sign-off (rig_daq.export.report_text); the
temperatures and the braking power; the camera's last image with L1/A1/A2; the events; and the
sha256 of the CSVs, run.json and of the manifest it writes beside itself (`<report>.MANIFEST.sha256`:
every file of the run, checked by `sha256sum -c`). A simulated or synthetic run says so on every page.

matplotlib's PdfPages makes it (plots and text pages alike, TrueType fonts so that the text can be
extracted and searched): one library for the plots and the document, no layout engine of our own.
"""

from __future__ import annotations

import hashlib
import io
from datetime import UTC, datetime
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
from rig_daq.timeaxis import hour_axis

from . import report_text as words
from .archive import archived
from .common import finished_run, write_into_place

A4 = (8.27, 11.69)
LINES_PER_PAGE = 68
PLOT_POINTS = 4000   # a series' points in the PDF (every k-th sample, the last kept): a small file, the same picture
MONO = {"family": "monospace", "size": 7.5}
MANIFEST = ".MANIFEST.sha256"   # beside the report: <report name without .pdf>.MANIFEST.sha256


def sha256(path: Path) -> str:
    with path.open("rb") as handle:
        return hashlib.file_digest(handle, "sha256").hexdigest()


def phases(events: pd.DataFrame, end_t_s: float) -> list[tuple[str, float, float]]:
    """(phase, start t_s, length s) from events.csv's phase rows."""
    rows = events[events["kind"] == "phase"][["t_s", "message"]].to_numpy().tolist()
    return [(str(name), float(t), float((rows[i + 1][0] if i + 1 < len(rows) else end_t_s) - t))
            for i, (t, name) in enumerate(rows)]


def manifest_path(report: Path) -> Path:
    return report.with_name(report.name.removesuffix(".pdf") + MANIFEST)


def _figure() -> Any:
    import matplotlib.pyplot as plt

    return plt.figure(figsize=A4)


def _text_figure(title: str, lines: list[str]) -> Any:
    fig = _figure()
    fig.text(0.06, 0.925, title, fontsize=11, weight="bold")
    for i, line in enumerate(lines):
        fig.text(0.06, 0.900 - i * 0.0122, line, fontdict=MONO)
    return fig


def _text_figures(title: str, lines: list[str]) -> list[Any]:
    return [_text_figure(title + (" (continued)" if start else ""), lines[start:start + LINES_PER_PAGE])
            for start in range(0, max(len(lines), 1), LINES_PER_PAGE)]


def _stamp(fig: Any, meta: RunMeta, page: int, pages: int) -> None:
    """The title block's line and "page n of N" on every page; the simulated banner where it applies."""
    fig.text(0.06, 0.972, f"Brake test report {words.report_number(meta)}", fontsize=9, weight="bold")
    fig.text(0.94, 0.972, f"page {page} of {pages}", fontsize=8, ha="right")
    power = words.f(meta.setpoints.braking_power_w, "W", 0)
    fig.text(0.06, 0.958, f"rig {meta.rig or 'unnamed'} · {meta.wheel} at {power} · {meta.outcome}", fontsize=7.5,
             color="#444")
    fig.text(0.06, 0.02, f"rig-daq {__version__} · run {meta.id}", fontsize=6.5, color="#666")
    if words.simulated(meta):
        fig.text(0.5, 0.94, words.SIMULATED, fontsize=13, weight="bold", color="#b42318", ha="center")


def _plot_figure(meta: RunMeta, frames: dict[str, pd.DataFrame], row: dict[str, Any]) -> Any:
    import matplotlib.pyplot as plt

    tcs, thermal, plc = (frames[n].iloc[stride(len(frames[n]), PLOT_POINTS)]
                         for n in ("thermocouples.csv", "thermal.csv", "plc.csv"))
    limits = meta.limits
    fig, (top, bottom, speed, load) = plt.subplots(4, 1, figsize=A4, height_ratios=[3, 1.6, 0.7, 0.7], sharex=True)
    fig.subplots_adjust(top=0.9, bottom=0.07, hspace=0.6)
    shown = labels()
    for frame, column, colour in ((tcs, "shoe_c", "#d1495b"), (tcs, "beam_c", "#edae49"), (tcs, "bolt_c", "#9c6644"),
                                  (thermal, "rim_c", "#00798c"), (thermal, "tyre_avg_c", "#30638e"),
                                  (thermal, "tyre_max_c", "#7a9cc6")):
        if column in frame and frame[column].notna().any():   # every recorded channel
            top.plot(frame["t_s"], frame[column], label=shown.get(column, column.removesuffix("_c")), color=colour,
                     lw=1)
    for limit, label, colour in ((limits.brake_c, "brake limit", "#d1495b"), (limits.tyre_c, "tyre limit", "#30638e")):
        if limit is not None:
            top.axhline(limit, color=colour, ls=":", lw=1, label=f"{label} {limit:g} °C")
    brake_on = row["brake_on_t_s"]
    curve = expected_for(meta) if brake_on is not None else None
    if curve is not None:
        t = np.asarray(curve["t_s"]) + brake_on
        top.plot(t, curve["shoe_c"], color="#d1495b", ls="--", lw=1, label=f"{shown['shoe_c']} (model)")
        top.plot(t, curve["tyre_avg_c"], color="#30638e", ls="--", lw=1, label=f"{shown['tyre_avg_c']} (model)")
    top.set_ylabel("temperature (°C)")
    top.set_title("Temperatures: measured (solid); the model at this power from its free-roll steady state, from "
                  "brake-on (dashed); limits (dotted)", fontsize=8)
    # below the axes, never over a curve
    top.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.03), ncol=5, frameon=False)
    top.grid(alpha=0.3)
    braking = plc[plc["phase"] == "braking"]
    bottom.plot(braking["t_s"], braking["braking_power_w"], color="#555", lw=0.8, label="braking power")
    if "free_roll_power_w" in plc and plc["free_roll_power_w"].notna().any():
        bottom.plot(plc["t_s"], plc["free_roll_power_w"], color="#1a7f37", lw=0.8, label="free-roll losses now")
    if row["braking_power_start_w"] is not None:
        bottom.axhline(row["braking_power_start_w"], color="#888", ls="--", lw=0.8,
                       label=f"braking power, first 5 min of braking ({row['braking_power_start_w']:.0f} W)")
        bottom.set_title(f"Braking power: start {row['braking_power_start_w']:.0f} W, end "
                         f"{row['braking_power_end_w']:.0f} W, drift {row['braking_power_drift_w']:+.0f} W",
                         fontsize=9)
    bottom.set_ylabel("power (W)")
    bottom.set_ylim(bottom=0)
    bottom.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=3, frameon=False)
    bottom.grid(alpha=0.3)
    # the rig's own channels, one a panel: the speed and the axle load it held
    for ax, column, scale, colour, name in ((speed, "speed_kmh", 1.0, "#6e7781", "speed (km/h)"),
                                            (load, "axle_force_n", 1e-3, "#8250df", "axle load (kN)")):
        ax.plot(plc["t_s"], plc[column] * scale, color=colour, lw=0.8)
        ax.set_ylabel(name, fontsize=8)
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
    hour_axis(load, float(plc["t_s"].max()) if len(plc) else 3600.0)
    load.set_xlabel("test time (h:mm)")
    return fig


def _camera_figure(folder: Path, meta: RunMeta, thermal: pd.DataFrame) -> tuple[Any, str]:
    """The last image the run kept, with L1/A1/A2 drawn (None when there is none); what was shown, in words."""
    import matplotlib.pyplot as plt

    from drivers.camera.flir import CameraFileError, read_export
    from drivers.camera.regions import TyreGeometry, draw_geometry

    kept = [f for f in thermal["file"].dropna().astype(str) if f and (folder / f).is_file()] if len(thermal) else []
    if not kept:
        return None, "no camera image was kept in this run folder"
    camera = meta.camera or {}
    try:
        image = read_export(folder / kept[-1], camera.get("emissivity"), camera.get("reflected_c"))
    except CameraFileError as exc:
        return None, f"the last image could not be read: {exc}"
    fig, ax = plt.subplots(figsize=A4)
    fig.subplots_adjust(top=0.88)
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
    return fig, said


def _cover(meta: RunMeta, row: dict[str, Any], tcs: pd.DataFrame, spans: list[tuple[str, float, float]],
           issued: str) -> list[str]:
    lines = [*words.title_block(meta, issued), "", *words.test_item(meta), "", *words.procedure(meta), "",
             *words.conditions(meta, tcs, row["test_time_s"]), "", "VERDICT", f"  {words.verdict(meta, row)}", ""]
    lines += ["  Phases (test time h:mm:ss, length)"]
    lines += [f"    {name:<12} from {words.duration(t)}  for {words.duration(length)}" for name, t, length in spans]
    return lines


def write_report(folder: str | Path, out: str | Path) -> Path:
    """The PDF report of the finished run ``folder`` at ``out``, and its manifest beside it;
    ExportError for a folder that is not one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.backends.backend_pdf import PdfPages

    record = finished_run(folder)
    folder, meta = record.path, record.meta
    frames = {name: record.stream(name) for name in FILES}
    row = run_row(meta, frames, checksum(folder))
    events = frames["events.csv"]
    end = max([float(f["t_s"].max()) for f in frames.values() if len(f)] or [0.0])
    spans = phases(events, end)
    files = [(p.relative_to(folder).as_posix(), p.stat().st_size, sha256(p)) for p in archived(folder)]
    manifest = "".join(f"{digest}  {meta.id}/{name}\n" for name, _, digest in files).encode()
    out = Path(out)
    where = manifest_path(out)
    issued = datetime.now(UTC).isoformat(timespec="seconds")

    def make() -> bytes:
        # made in memory (a few hundred kB), then written in one go: a full disk is one clean OSError,
        # not a PDF writer failing half-way through its own close
        camera_fig, camera = _camera_figure(folder, meta, frames["thermal.csv"])
        images = sum(name.startswith("camera/") for name, _, _ in files)
        record_lines = [f"The run's record: {len(files)} files (the camera's {images} images included), each with its "
                        "sha256 in the manifest beside this report:",
                        f"  {where.name}   sha256 {hashlib.sha256(manifest).hexdigest()}",
                        f"  check it with: sha256sum -c {where.name}   (in the folder that holds {meta.id}/)", "",
                        f"camera: {camera}", f"data checksum (the catalog's): {row['checksum']}", "",
                        "sha256 of the CSVs and run.json                                     bytes  file"]
        record_lines += [f"{digest}  {size:>10}  {name}" for name, size, digest in files if "/" not in name]
        figures = [_text_figure("Brake test report", _cover(meta, row, frames["thermocouples.csv"], spans, issued)),
                   *_text_figures("Instruments, results, remarks and sign-off",
                                  [*words.instruments(meta), "", *words.results(meta, row), "", *words.remarks(meta),
                                   "", *words.sign_off(meta)]),
                   _plot_figure(meta, frames, row), *([camera_fig] if camera_fig is not None else []),
                   *_text_figures(f"Events ({len(events)}, test time h:mm:ss)",
                                  [f"{words.duration(r.t_s)}  {r.kind:<8} {r.message}" for r in events.itertuples()]),
                   *_text_figures(f"The record of run {meta.id}", record_lines)]
        made = io.BytesIO()
        with matplotlib.rc_context({"pdf.fonttype": 42}), PdfPages(made, metadata={
                "Title": f"rig-daq test report {meta.id}", "Author": meta.operator,
                "Subject": f"{meta.wheel} at {meta.setpoints.braking_power_w} W",
                "Keywords": f"{meta.rig} {meta.outcome} {meta.source}", "Creator": f"rig-daq {__version__}"}) as pdf:
            for page, fig in enumerate(figures, 1):
                _stamp(fig, meta, page, len(figures))
                pdf.savefig(fig)
                plt.close(fig)
        return made.getvalue()

    made = make()
    write_into_place(where, lambda tmp: tmp.write_bytes(manifest))
    try:
        return write_into_place(out, lambda tmp: tmp.write_bytes(made))
    except BaseException:   # the two go together: the manifest just written goes with a report that could not be
        where.unlink(missing_ok=True)
        raise

"""A run folder written out as the old rig's three programs would have logged it, with clocks off.

The formats follow their makers' documents, not our readers: NI's LVM specification (header,
segment headers, Time_Pref, Decimal_Separator), TDMS through npTDMS's own writer, the PLC GUI's CSV
(the column map's defaults), FLIR radiometric JPEGs with the EXIF DateTimeOriginal and
SubSecTimeOriginal a camera writes, and FLIR Tools CSV exports with their header block. Each
source's clock is the true time plus its offset; the PLC PC's clock is put on whole seconds, as
its GUI logged. Used by the round-trip tests and bench/import.py.
"""

from __future__ import annotations

import json
import math
import shutil
from datetime import UTC, datetime
from pathlib import Path
from zoneinfo import ZoneInfo

import numpy as np
import pandas as pd
from PIL import Image

from drivers.camera.flir import read_flir_jpeg
from plc_sim.plant import constants
from rig_daq.legacy.mapping import PlcLogMap, ThermocoupleMap
from rig_daq.legacy.thermocouples import LABVIEW_EPOCH_S  # checked by hand in tests/legacy/test_readers.py

# the old programs' names, as the column map's defaults describe them (the lab's legacy.toml)
PLC_LOG = PlcLogMap()
PLC_COLUMNS = PLC_LOG.columns
TC_CHANNELS = ThermocoupleMap().channels


def epoch_s(utc: pd.Series) -> np.ndarray:
    """Seconds since 1970 of a run folder's utc column."""
    return pd.to_datetime(utc, utc=True).to_numpy(dtype="datetime64[ns]").astype(np.int64) / 1e9


def _local(seconds: float, zone: ZoneInfo) -> datetime:
    return datetime.fromtimestamp(seconds, UTC).astimezone(zone).replace(tzinfo=None)


def write_plc_gui(run: Path, path: Path, shift_s: float, zone: ZoneInfo, sep: str = ",") -> None:
    """The PLC GUI's 1 Hz log: Time (dd/mm/yyyy hh:mm:ss on the PLC PC) and the five measured values."""
    plc = pd.read_csv(run / "plc.csv")
    clock = epoch_s(plc["utc"]) + shift_s
    out = pd.DataFrame({"Time": [_local(round(c), zone).strftime(PLC_LOG.time_format) for c in clock]})
    for ours, theirs in PLC_COLUMNS.items():
        out[theirs] = plc[ours].map(lambda v: f"{v:.4f}")
    out.to_csv(path, index=False, sep=sep, lineterminator="\r\n")


def _lvm_time(moment: datetime, decimal: str) -> str:
    return moment.strftime("%H:%M:%S.") + f"{moment.microsecond:06d}".replace(".", decimal)


def write_lvm(run: Path, path: Path, offset_s: float, zone: ZoneInfo, segment_s: float = 3600.0,
              separator: str = "Tab", decimal: str = ".", time_pref: str = "Relative") -> None:
    """The LabVIEW program's log (NI LVM 2.0): one segment per ``segment_s`` of samples."""
    sep = {"Tab": "\t", "Comma": ","}[separator]
    tcs = pd.read_csv(run / "thermocouples.csv")
    clock = epoch_s(tcs["utc"]) + offset_s
    values = np.column_stack([tcs[f"{n}_c"].to_numpy() for n in TC_CHANNELS])
    number = lambda v: f"{v:.6f}".replace(".", decimal)  # noqa: E731
    start = _local(clock[0], zone)
    lines = ["LabVIEW Measurement" + sep, "Writer_Version" + sep + "2", "Reader_Version" + sep + "2",
             "Separator" + sep + separator, "Decimal_Separator" + sep + decimal, "Multi_Headings" + sep + "No",
             "X_Columns" + sep + "One", "Time_Pref" + sep + time_pref, "Operator" + sep + "lab",
             "Date" + sep + start.strftime("%Y/%m/%d"), "Time" + sep + _lvm_time(start, decimal),
             "***End_of_Header***" + sep, ""]
    edges = np.searchsorted(clock, np.arange(clock[0], clock[-1] + segment_s, segment_s))
    edges = list(dict.fromkeys([*edges.tolist(), clock.size]))
    n_channels = len(TC_CHANNELS)
    for a, b in zip(edges, edges[1:], strict=False):
        if b <= a:
            continue
        seg_start = _local(clock[a], zone)
        dx = float(np.median(np.diff(clock[a:b]))) if b - a > 1 else 0.1
        lines += [sep.join(["Channels", str(n_channels)] + [""] * (n_channels - 1)),
                  sep.join(["Samples"] + [str(b - a)] * n_channels),
                  sep.join(["Date"] + [seg_start.strftime("%Y/%m/%d")] * n_channels),
                  sep.join(["Time"] + [_lvm_time(seg_start, decimal)] * n_channels),
                  sep.join(["X_Dimension"] + ["Time"] * n_channels),
                  sep.join(["X0"] + ["0.0000000000000000E+0"] * n_channels),
                  sep.join(["Delta_X"] + [number(dx)] * n_channels),
                  "***End_of_Header***" + sep,
                  sep.join(["X_Value", *TC_CHANNELS.values(), "Comment"])]
        if time_pref == "Absolute":
            x = clock[a:b] - LABVIEW_EPOCH_S
        else:   # relative to the segment's Date/Time, which has microseconds
            x = clock[a:b] - (seg_start.replace(tzinfo=zone).timestamp())
        lines += [sep.join([number(xi), *map(number, row)]) for xi, row in zip(x, values[a:b], strict=True)]
        lines.append("")
    path.write_text("\r\n".join(lines), encoding="utf-8")


def write_tdms(run: Path, path: Path, offset_s: float, segment_s: float = 3600.0) -> None:
    """The same log as TDMS, through npTDMS's writer: group Temperatures, a waveform per channel."""
    from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

    tcs = pd.read_csv(run / "thermocouples.csv")
    clock = epoch_s(tcs["utc"]) + offset_s
    dx = float(np.median(np.diff(clock)))
    start = np.datetime64(int(round(clock[0] * 1e6)), "us")
    props = {"wf_start_time": start, "wf_increment": dx, "wf_start_offset": 0.0, "unit_string": "degC"}
    per = max(int(segment_s / dx), 1)
    with TdmsWriter(path) as writer:
        for a in range(0, clock.size, per):
            writer.write_segment([RootObject({"program": "rig thermocouples"}), GroupObject("Temperatures")] + [
                ChannelObject("Temperatures", column, tcs[f"{name}_c"].to_numpy()[a:a + per], properties=props)
                for name, column in TC_CHANNELS.items()])


def exif_segment(moment: datetime) -> bytes:
    """A JPEG APP1 segment with a FLIR T640's EXIF: make, model, DateTimeOriginal and its milliseconds."""
    exif = Image.Exif()
    exif[0x010F] = "FLIR Systems AB"
    exif[0x0110] = "FLIR T640"
    ifd = exif.get_ifd(0x8769)
    ifd[0x9003] = moment.strftime("%Y:%m:%d %H:%M:%S")
    ifd[0x9291] = f"{moment.microsecond // 1000:03d}"
    data = exif.tobytes()
    return b"\xff\xe1" + (len(data) + 2).to_bytes(2, "big") + data


def capture_utc(run: Path) -> np.ndarray:
    """When the simulator took each image of thermal.csv (s since 1970). thermal.csv has when the run
    noticed it, up to a poll or more later; the simulator takes image N at (N − 1) camera intervals
    of simulated time, which is the run's test time (without camera faults, which skip numbers)."""
    thermal = pd.read_csv(run / "thermal.csv")
    start = epoch_s(pd.Series([json.loads((run / "run.json").read_text())["started_utc"]]))[0]
    numbers = thermal["file"].str.extract(r"IR_(\d+)\.", expand=False).astype(float).to_numpy()
    return start + (numbers - 1) * constants()["sensors"]["camera_interval_s"]


def write_camera_jpegs(run: Path, folder: Path, offset_s: float, zone: ZoneInfo) -> None:
    """The run's radiometric JPEGs with the camera's EXIF capture time (its clock) put in."""
    folder.mkdir(parents=True, exist_ok=True)
    thermal = pd.read_csv(run / "thermal.csv")
    for name, clock in zip(thermal["file"], capture_utc(run) + offset_s, strict=True):
        data = (run / name).read_bytes()
        (folder / Path(name).name).write_bytes(data[:2] + exif_segment(_local(clock, zone)) + data[2:])


def write_tools_csv(run: Path, folder: Path, header: bool = True, decimals: int = 3) -> None:
    """FLIR Tools CSV exports of the run's images: header block and ``Frame 1``, or bare matrices."""
    folder.mkdir(parents=True, exist_ok=True)
    thermal = pd.read_csv(run / "thermal.csv")
    for name in thermal["file"]:
        thermogram = read_flir_jpeg(run / name)
        r = thermogram.radiometry
        rows = [",".join(f"{v:.{decimals}f}" for v in row) for row in thermogram.celsius]
        if header:
            lines = [f"File:,C:\\FLIR\\{Path(name).name}", "",
                     f"Parameters:,Emissivity:,{r.emissivity:.2f}",
                     f",Refl. temp.:,{r.reflected_k - 273.15:.1f} °C", f",Distance:,{r.object_distance_m:.1f} m",
                     f",Relative humidity:,{r.relative_humidity * 100:.0f} %",
                     f",Atmospheric temp.:,{r.atmosphere_k - 273.15:.1f} °C",
                     f",External optics temp.:,{r.ir_window_k - 273.15:.1f} °C",
                     f",External optics transmission:,{r.ir_window_transmission:.2f}", "",
                     "Frame 1," + rows[0], *("," + row for row in rows[1:])]
        else:
            lines = rows
        (folder / (Path(name).stem + ".csv")).write_text("\r\n".join(lines) + "\r\n", encoding="utf-8")


def export_run(run: Path, out: Path, offsets: dict[str, float], thermocouples: str = "lvm", camera: str = "jpeg",
               timezone: str = "UTC", **lvm: str) -> dict[str, object]:
    """Write ``run`` as the old rig's files into ``out``; returns their paths and the true offsets
    (source clock − PLC PC clock), which an import should find."""
    zone = ZoneInfo(timezone)
    out.mkdir(parents=True, exist_ok=True)
    first_utc = float(epoch_s(pd.read_csv(run / "plc.csv", nrows=1)["utc"])[0])
    plc_shift = math.ceil(first_utc) - first_utc   # the PLC PC logged on its own whole seconds
    plc_path = out / "plc_gui.csv"
    write_plc_gui(run, plc_path, plc_shift, zone)
    tc_path = out / f"thermocouples.{thermocouples}"
    tc_offset = offsets.get("thermocouples", 0.0)
    if thermocouples == "lvm":
        write_lvm(run, tc_path, tc_offset, zone, **lvm)
    elif thermocouples == "tdms":
        write_tdms(run, tc_path, tc_offset)
    else:
        raise ValueError(f"thermocouple format {thermocouples!r}: lvm or tdms")
    cam_dir = out / "camera"
    if cam_dir.exists():
        shutil.rmtree(cam_dir)
    if camera == "jpeg":
        write_camera_jpegs(run, cam_dir, offsets.get("camera", 0.0), zone)
    elif camera in ("tools-csv", "matrix"):
        write_tools_csv(run, cam_dir, header=camera == "tools-csv")
    else:
        raise ValueError(f"camera format {camera!r}: jpeg, tools-csv or matrix")
    first_capture = float(capture_utc(run)[0]) - first_utc   # the first image after the PLC log's first row
    return {"plc": plc_path, "thermocouples": tc_path, "camera": cam_dir,
            "true_offsets": {"thermocouples": tc_offset - plc_shift, "camera": offsets.get("camera", 0.0) - plc_shift},
            "plc_shift_s": plc_shift, "first_capture_after_plc_start_s": first_capture}

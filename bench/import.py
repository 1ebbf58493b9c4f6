"""Importing an 8 h test of the old rig (`rig-daq import`) against reading the same files with pandas alone.

A full simulated 8 h test (288,000 thermocouple rows, 960 images) is written in the old rig's
formats (rig_testdata.legacy_export: LabVIEW LVM, PLC GUI CSV, FLIR Tools CSV exports and radiometric
JPEGs), then imported; the peer is pandas.read_csv on the same LVM, PLC and CSV files, which only
parses them (no times, checks, statistics, alignment or run folder). Prints both wall times and
their ratio (target: import ≤ 3× pandas), the JPEG import beside it, and the stages.

    python bench/import.py [--repeats N]
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd
from _timing import machine, median_time

from drivers.config import CameraConfig
from plc_sim.harness import SERVICE_SIM_DEFAULTS
from plc_sim.rig import scaled_camera
from rig_daq.legacy.importer import ImportRequest, import_test
from rig_testdata.legacy_export import export_run


def _lvm_header_lines(path: Path) -> int:
    with path.open() as handle:
        for number, line in enumerate(handle):
            if line.startswith("X_Value"):
                return number
    raise ValueError(f"{path}: no X_Value line")


def pandas_alone(files: dict, camera: Path) -> int:
    """Parse every file with pandas.read_csv: the LVM data block, the PLC log, each FLIR Tools CSV."""
    rows = len(pd.read_csv(files["thermocouples"], sep="\t", skiprows=_lvm_header_lines(files["thermocouples"])))
    rows += len(pd.read_csv(files["plc"]))
    for path in sorted(camera.iterdir()):
        rows += len(pd.read_csv(path, skiprows=10, header=None, encoding="utf-8"))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="rig-daq-bench-import-") as tmp:
        tmp = Path(tmp)
        print("running an 8 h simulated test …", file=sys.stderr, flush=True)
        done = subprocess.run([sys.executable, "-m", "rig_daq", "run", "--sim", "--wheel", "dual-steel", "--power",
                               "2500", "--out", str(tmp / "runs"), "--json", "--quiet"], capture_output=True,
                              text=True, check=True)
        run = tmp / "runs" / json.loads(done.stdout)["id"]
        start = time.perf_counter()
        files = export_run(run, tmp / "legacy", {"thermocouples": -3.0, "camera": 7.0})
        jpegs = files["camera"].rename(tmp / "jpeg")
        tools = export_run(run, tmp / "legacy-csv", {}, camera="tools-csv")["camera"]
        print(f"written in the old formats in {time.perf_counter() - start:.1f} s", file=sys.stderr)
        cam = scaled_camera(CameraConfig(), *SERVICE_SIM_DEFAULTS["camera_size"])
        legacy_map = tmp / "legacy.toml"
        legacy_map.write_text(f"[camera]\nline_l1 = {[list(p) for p in cam.line_l1]}\n"
                              f"region_a1 = {list(cam.region_a1)}\nregion_a2 = {list(cam.region_a2)}\n")
        tc_rows = sum(1 for _ in files["thermocouples"].open()) - _lvm_header_lines(files["thermocouples"]) - 1
        print(f"{tc_rows} thermocouple rows, {len(list(jpegs.iterdir()))} images")

        stages: list[tuple[str, float]] = []

        def do_import(camera: Path, out: Path) -> dict:
            shutil.rmtree(out, ignore_errors=True)
            stages.clear()

            def say(text: str) -> None:   # each stage's start
                stages.append((text, time.perf_counter()))

            _, meta = import_test(ImportRequest(wheel="dual-steel", braking_power_w=2500, plc=files["plc"],
                                                out=out, thermocouples=[files["thermocouples"]], camera=[camera],
                                                map_path=legacy_map, ambient_c=25.0), say)
            stages.append(("", time.perf_counter()))
            return meta

        peer_s, rows = median_time(args.repeats, pandas_alone, files, tools)
        csv_s, meta = median_time(args.repeats, do_import, tools, tmp / "imported-csv")
        csv_stages = list(stages)
        jpeg_s, meta_jpeg = median_time(args.repeats, do_import, jpegs, tmp / "imported-jpeg")
        print(f"machine: {machine()}, Python {platform.python_version()}")
        print(f"pandas.read_csv alone (LVM + PLC + 960 FLIR Tools CSV, {rows} rows): {peer_s:6.2f} s")
        print(f"rig-daq import, FLIR Tools CSV exports:                          {csv_s:6.2f} s   "
              f"{csv_s / peer_s:.2f}× pandas (target ≤ 3×)")
        print(f"rig-daq import, radiometric JPEGs:                               {jpeg_s:6.2f} s   "
              f"{jpeg_s / peer_s:.2f}× pandas")
        print("stages of the CSV import:")
        for (text, began), (_, ended) in zip(csv_stages, csv_stages[1:], strict=False):
            print(f"  {ended - began:6.2f} s  {text.split(' /')[0]}")
        offsets = meta_jpeg["imported"]["offsets"]
        print(f"offsets found (JPEG import): thermocouples {offsets['thermocouples']['used_s']:+.2f} s "
              f"(true {files['true_offsets']['thermocouples']:+.2f}), camera {offsets['camera']['used_s']:+.2f} s "
              f"(true {files['true_offsets']['camera']:+.2f})")
        del meta


if __name__ == "__main__":
    main()

"""Export speed of an 8 h test (4 h free roll + 4 h braking, thermocouples at 10 Hz): MDF4, csv-zip,
Parquet and the PDF report, against asammdf reading the MDF4 file back (every channel) and pandas
reading the run's CSVs, in the same run. Target: MDF4 ≤ 10 s on 2 cores.

    python bench/export.py [--run RUN_DIR]   # default: `rig-daq run --sim` makes the run first (~1–2 min)
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _timing import machine

from rig_daq.export.formats import export
from rig_daq.export.report import write_report
from rig_daq.record import read_csv
from rig_daq.schema import FILES


def simulated_run(out: Path) -> Path:
    print("making an 8 h simulated test (rig-daq run --sim, 4 h free roll + 4 h braking)…", flush=True)
    done = subprocess.run([sys.executable, "-m", "rig_daq", "run", "--sim", "--wheel", "dual-steel", "--power", "2500",
                           "--free-roll-h", "4", "--braking-h", "4", "--out", str(out), "--json", "--quiet"],
                          capture_output=True, text=True, check=False)
    if done.returncode not in (0, 3):
        raise SystemExit(done.stderr)
    return out / json.loads(done.stdout)["id"]


def timed(fn, *args, **kwargs) -> float:   # noqa: ANN001
    started = time.perf_counter()
    fn(*args, **kwargs)
    return time.perf_counter() - started


def read_mdf(path: Path) -> int:
    from asammdf import MDF

    samples = 0
    with MDF(path) as mdf:
        for index, group in enumerate(mdf.groups):
            for channel in group.channels[1:]:   # the master (time) is read with each channel
                samples += len(mdf.get(channel.name, group=index).samples)
    return samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, help="an existing finished run folder")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        run = args.run or simulated_run(work / "runs")
        rows = {name: len(read_csv(run, name, ("t_s",))) for name in FILES}
        print(f"machine: {machine()}\nrun: {run.name}: " + ", ".join(f"{n} {r:,}" for n, r in rows.items()))
        figures = {
            "pandas reads the CSVs (baseline)": timed(lambda: [read_csv(run, n) for n in FILES]),
            "export mdf4": timed(export, run, "mdf4", work / "run.mf4"),
        }
        started = time.perf_counter()
        samples = read_mdf(work / "run.mf4")
        figures["asammdf reads the MDF4 back (peer)"] = time.perf_counter() - started
        figures["export csv-zip (no images)"] = timed(export, run, "csv-zip", work / "run.zip", images=False)
        figures["export parquet"] = timed(export, run, "parquet", work / "pq")
        figures["report (PDF)"] = timed(write_report, run, work / "report.pdf")
        peer = figures["asammdf reads the MDF4 back (peer)"]
        print(f"{'step':<38} {'s':>7} {'× asammdf read':>15}")
        for step, seconds in figures.items():
            print(f"{step:<38} {seconds:7.2f} {seconds / peer:15.2f}")
        size = (work / "run.mf4").stat().st_size
        print(f"MDF4: {size / 1e6:.1f} MB, {samples:,} samples read back; "
              f"target ≤ 10 s: {'met' if figures['export mdf4'] <= 10 else 'NOT met'}")


if __name__ == "__main__":
    main()

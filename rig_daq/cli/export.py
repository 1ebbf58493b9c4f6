"""`rig-daq export` and `rig-daq report`: a finished run for the automotive tools, and its PDF report."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from rig_daq.export import FORMAT_NAMES

SUFFIX = {"mdf4": ".mf4", "csv-zip": ".zip", "parquet": "-parquet"}


def register(commands: argparse._SubParsersAction) -> None:
    e = commands.add_parser("export", help="a finished run as MDF4, one zip, or Parquet",
                            description="mdf4: ASAM MDF 4.10 (asammdf), one channel group per stream, units and "
                                        "descriptions from the schema, run.json and events.csv attached. csv-zip: "
                                        "the run folder as one archive. parquet: a folder of one file per stream.")
    e.add_argument("run_dir", type=Path, metavar="RUN_DIR")
    e.add_argument("--format", required=True, choices=FORMAT_NAMES)
    e.add_argument("--out", type=Path, metavar="PATH",
                   help="the file (a folder for parquet); default: in the current folder, the run's id with "
                        ".mf4, .zip or -parquet")
    e.add_argument("--no-images", action="store_true", help="csv-zip: leave the camera exports out")
    e.set_defaults(handler=_export, prog=e.prog)

    r = commands.add_parser("report", help="the test report of a finished run (PDF)",
                            description="The one document a lab signs and sends: identity and the sha256 of every "
                                        "file, setpoints and limits, outcome, phases, plots, events, the camera's "
                                        "last image and the prediction at brake-on against what happened.")
    r.add_argument("run_dir", type=Path, metavar="RUN_DIR")
    r.add_argument("--out", type=Path, metavar="FILE.pdf", help="default: <run id>-report.pdf in the current folder")
    r.set_defaults(handler=_report, prog=r.prog)


def _export(args: argparse.Namespace) -> int:
    from rig_daq.export.formats import export

    out = args.out or Path(args.run_dir.resolve().name + SUFFIX[args.format])   # not in the data folder: no run there
    started = time.perf_counter()
    path = export(args.run_dir, args.format, out, images=not args.no_images)
    size = path.stat().st_size if path.is_file() else sum(p.stat().st_size for p in path.iterdir())
    print(f"{args.format}: {path} ({size / 1e6:.2f} MB, {time.perf_counter() - started:.1f} s)")
    return 0


def _report(args: argparse.Namespace) -> int:
    from rig_daq.export.report import write_report

    out = args.out or Path(args.run_dir.resolve().name + "-report.pdf")
    started = time.perf_counter()
    path = write_report(args.run_dir, out)
    print(f"report: {path} ({path.stat().st_size / 1e3:.0f} kB, {time.perf_counter() - started:.1f} s)")
    return 0

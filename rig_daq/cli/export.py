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
    e.add_argument("--out", type=_out_path, metavar="PATH",
                   help="the file (a folder for parquet), whose folder must exist; an existing folder: written "
                        "inside it; default: in the current folder; the name is the run folder's with .mf4, .zip "
                        "or -parquet. Never inside the run folder")
    e.add_argument("--force", action="store_true", help="replace an export of the same name that rig-daq wrote")
    e.add_argument("--no-images", action="store_true", help="csv-zip: leave the camera exports out")
    e.set_defaults(handler=_export, prog=e.prog)

    r = commands.add_parser("report", help="the test report of a finished run (PDF)",
                            description="The one document a lab signs and sends: identity and the sha256 of every "
                                        "file, setpoints and limits, outcome, phases, plots, events, the camera's "
                                        "last image and the prediction at brake-on against what happened.")
    r.add_argument("run_dir", type=Path, metavar="RUN_DIR")
    r.add_argument("--out", type=_out_path, metavar="FILE.pdf",
                   help="the PDF (its folder must exist), or an existing folder to write <run>-report.pdf in; "
                        "default: the current folder. Never inside the run folder")
    r.add_argument("--force", action="store_true", help="replace a file of the same name")
    r.set_defaults(handler=_report, prog=r.prog)


def _out_path(text: str) -> Path:
    if not text.strip():
        raise argparse.ArgumentTypeError("is empty: name a file or an existing folder")
    return Path(text)


def _export(args: argparse.Namespace) -> int:
    from rig_daq.export.common import export_target
    from rig_daq.export.formats import export

    out = export_target(args.run_dir, args.out, SUFFIX[args.format], args.force)
    started = time.perf_counter()
    path = export(args.run_dir, args.format, out, images=not args.no_images)
    size = path.stat().st_size if path.is_file() else sum(p.stat().st_size for p in path.iterdir())
    print(f"{args.format}: {path} ({size / 1e6:.2f} MB, {time.perf_counter() - started:.1f} s)")
    return 0


def _report(args: argparse.Namespace) -> int:
    from rig_daq.export.common import ExportError, export_target
    from rig_daq.export.report import manifest_path, write_report

    out = export_target(args.run_dir, args.out, "-report.pdf", args.force)
    manifest = manifest_path(out)
    if (manifest.exists() or manifest.is_symlink()) and not args.force:
        raise ExportError(f"{manifest} exists: choose another --out, or --force to replace it")
    started = time.perf_counter()
    path = write_report(args.run_dir, out)
    print(f"report: {path} ({path.stat().st_size / 1e3:.0f} kB, {time.perf_counter() - started:.1f} s)")
    print(f"manifest: {manifest} (every file of the run; `sha256sum -c {manifest.name}` in the folder that holds "
          f"{Path(args.run_dir).resolve().name}/ checks them)")
    return 0

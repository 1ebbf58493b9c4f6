"""`rig-daq camera …`: read an export and check the L1 / A1 / A2 geometry of the rig config."""

from __future__ import annotations

import argparse
from pathlib import Path

from rig_daq.config import RigConfig, load_config

from .output import emit_json, table


def register(commands: argparse._SubParsersAction) -> None:
    top = commands.add_parser("camera", help="thermal-camera exports: statistics and geometry check")
    sub = top.add_subparsers(dest="camera_command", required=True, metavar="ACTION")
    p = sub.add_parser("stats", help="tyre (L1), maximum tyre (A1) and rim (A2) temperatures of exports",
                       description="tyre (L1), maximum tyre (A1) and rim (A2) temperatures of exports")
    p.add_argument("files", nargs="+", type=Path, metavar="EXPORT", help="radiometric .jpg or .csv matrix")
    p.add_argument("--config", type=Path, metavar="rig.toml", help="geometry and overrides (default: built-in)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(handler=_stats, prog=p.prog)
    p = sub.add_parser("annotate", help="draw L1, A1 and A2 on an export, to check the geometry",
                       description="draw L1, A1 and A2 on an export, to check the geometry")
    p.add_argument("file", type=Path, metavar="EXPORT")
    p.add_argument("--out", type=Path, required=True, metavar="FILE.png")
    p.add_argument("--config", type=Path, metavar="rig.toml")
    p.set_defaults(handler=_annotate, prog=p.prog)


def _config(path: Path | None) -> RigConfig:
    return load_config(path) if path else RigConfig()


def _stats(args: argparse.Namespace) -> int:
    from drivers.camera import read_export
    from drivers.camera.regions import TyreGeometry, tyre_statistics

    cam = _config(args.config).camera
    geometry = TyreGeometry.from_config(cam)
    rows = []
    for path in args.files:
        image = read_export(path, cam.emissivity, cam.reflected_c)
        rows.append({"file": str(path), **tyre_statistics(image.celsius, geometry, str(path))})
    if args.json:
        emit_json(rows)
    else:
        print(table([(r["file"], r["tyre_avg_c"], r["tyre_max_c"], r["rim_c"]) for r in rows],
                    header=("export", "tyre (L1) °C", "max tyre (A1) °C", "rim (A2) °C")))
    return 0


def _annotate(args: argparse.Namespace) -> int:
    from drivers.camera import read_export
    from drivers.camera.regions import TyreGeometry, annotate

    cam = _config(args.config).camera
    image = read_export(args.file, cam.emissivity, cam.reflected_c)
    out = annotate(image.celsius, TyreGeometry.from_config(cam), args.out, title=args.file.name)
    print(f"wrote {out}")
    return 0

"""`rig-daq import`: bring a test recorded by the old rig (LabVIEW, FLIR Tools, PLC GUI) in as a run folder."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rig_daq.thermal import tested_wheels

from .output import emit_json, table


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser(
        "import", help="import a test recorded by the old rig's programs as a run folder",
        description="Import one test recorded by the old rig: the PLC GUI's CSV (the reference clock; phases and "
                    "braking power come from it), LabVIEW's thermocouple log (.lvm, .tdms or .csv) and the FLIR "
                    "images (radiometric .jpg or FLIR Tools .csv). The other PCs' clock offsets are found from "
                    "the data (brake-on) unless given. Exit 0 imported, 2 bad input (nothing written), 1 error.")
    p.add_argument("--wheel", required=True, choices=tested_wheels(), metavar="WHEEL",
                   help=", ".join(tested_wheels()) + " (the wheels the old rig tested)")
    p.add_argument("--braking-power", required=True, type=float, metavar="WATTS", help="the test's braking power (W)")
    p.add_argument("--plc", required=True, type=Path, metavar="FILE", help="the PLC GUI's CSV log")
    p.add_argument("--thermocouples", nargs="+", type=Path, default=[], metavar="FILE",
                   help="LabVIEW's thermocouple log(s): .lvm, .tdms or .csv")
    p.add_argument("--camera", nargs="+", type=Path, default=[], metavar="DIR|FILE",
                   help="the camera exports: folders or files (.jpg radiometric, .csv FLIR Tools)")
    p.add_argument("--map", type=Path, metavar="legacy.toml", help="column names, time formats, time zone and "
                                                                   "camera geometry (deploy/legacy.example.toml)")
    p.add_argument("--offset", action="append", default=[], metavar="SOURCE=SECONDS",
                   help="a source's clock minus the PLC PC's, instead of the one found (thermocouples, camera; "
                        "for CSV exports: the first image's time after the PLC log's first row)")
    p.add_argument("--ambient", type=float, metavar="C", help="the lab's temperature (default: the thermocouples' "
                                                              "first minute)")
    p.add_argument("--operator", default="", help="who ran the test")
    p.add_argument("--notes", default="", help="free text kept in run.json")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="data folder; the run gets a folder in it")
    p.add_argument("--rig", metavar="NAME", help="the old rig's name in the store (default: this machine's host name)")
    p.add_argument("--store", type=Path, metavar="DIR", help="also publish the imported run to this store")
    p.add_argument("--json", action="store_true", help="print run.json (progress goes to stderr)")
    p.set_defaults(handler=_import, prog=p.prog)


def _import(args: argparse.Namespace) -> int:
    from rig_daq.legacy.importer import ImportRequest, import_test, parse_offsets
    from rig_daq.store import note_in_events, settle

    request = ImportRequest(wheel=args.wheel, braking_power_w=args.braking_power, plc=args.plc, out=args.out,
                            thermocouples=args.thermocouples, camera=args.camera, map_path=args.map,
                            offsets=parse_offsets(args.offset), operator=args.operator, notes=args.notes,
                            ambient_c=args.ambient, rig=args.rig or "")

    def say(text: str) -> None:
        print(f"rig-daq import: {text}…", file=sys.stderr, flush=True)

    folder, meta = import_test(request, say)
    problem = settle(folder, args.store, note_in_events(folder))
    if problem:
        print(f"warning: {problem}", file=sys.stderr)
    if args.json:
        emit_json(meta)
        return 0
    info = meta["imported"]
    rows = [("run folder", str(folder)), ("wheel", meta["wheel"]),
            ("braking power", f"{meta['setpoints']['braking_power_w']:g} W requested; free roll "
                              f"{meta['setpoints']['free_roll_power_w']:.1f} W"),
            ("free roll / braking", "{free_roll:.2f} h / {braking:.2f} h".format(**meta["durations_h"])),
            ("files", f"{len(info['originals'])} (sha256 in run.json)")]
    for kind, record in info["offsets"].items():
        if record["clock"]:
            found = "—" if record["estimated_s"] is None else f"{record['estimated_s']:+.2f} s"
            rows.append((f"{kind} clock", f"{record['used_s']:+.2f} s used; found {found} from the "
                                          f"{record['how']}"))
        else:
            rows.append((f"{kind} start", f"first image {record['first_image_after_plc_start_s']:+.2f} s after the "
                                          f"PLC log's start ({record['how']})"))
    print(table(rows))
    for text in info["warnings"]:
        print(f"warning: {text}")
    return 0

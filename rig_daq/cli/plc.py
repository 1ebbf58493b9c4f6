"""`rig-daq plc export`: the DB map as TIA Portal external sources, for the PLC programmer."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("plc", help="the PLC side: export the data blocks for TIA Portal",
                            description="The PLC side of the S7 wire.")
    actions = p.add_subparsers(dest="plc_command", required=True, metavar="ACTION", parser_class=type(p))
    e = actions.add_parser("export", help="write DB10/DB11/DB12 as TIA Portal external source files and a README",
                           description="Write the data blocks of the DB map as TIA Portal external source files "
                                       "(.db, non-optimised, in map order so the offsets match) and a README for "
                                       "the PLC programmer: import, PUT/GET, what the program must do.")
    e.add_argument("--out", required=True, type=Path, metavar="DIR", help="folder to write into (made if missing)")
    e.set_defaults(handler=_export, prog=e.prog)


def _export(args: argparse.Namespace) -> int:
    from drivers.s7.tia import export  # here: it imports snap7 (~0.15 s), which no other command here needs

    for path in export(args.out):
        print(path)
    return 0

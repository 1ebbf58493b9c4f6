"""`rig-daq check`: commissioning, one line per configured device with ✓/✗ and the next step."""

from __future__ import annotations

import argparse
from pathlib import Path

from rig_daq.config import load_config

from .output import emit_json


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("check", help="check every configured device over its wire (commissioning)",
                            description="Check each device of rig.toml over its wire: PLC (reachable, rack/slot, "
                                        "DB10-12 present and large enough, PUT/GET, heartbeat echo), load cell, "
                                        "CAN thermocouple module (or NI-DAQmx), camera folder and geometry, data "
                                        "folder. Exit 0 when all are fine, 1 otherwise.")
    p.add_argument("--config", required=True, type=Path, metavar="rig.toml")
    p.add_argument("--data-dir", type=Path, metavar="DIR", help="where runs go (default: [service] data_dir)")
    p.add_argument("--seconds", type=float, default=3.0, metavar="S", help="how long to listen to CAN and the "
                                                                           "heartbeat echo (default 3)")
    p.add_argument("--annotated", type=Path, metavar="FILE.png",
                   help="where to draw L1/A1/A2 on the newest export (default camera-check.png beside rig.toml)")
    p.add_argument("--json", action="store_true", help='{"devices": [{"name", "ok", "address", "detail", …}]}')
    p.set_defaults(handler=_check, prog=p.prog)


def _check(args: argparse.Namespace) -> int:
    if args.seconds <= 0:
        raise ValueError(f"--seconds must be > 0, got {args.seconds:g}")
    config = load_config(args.config)
    data_dir = args.data_dir or Path(config.service.data_dir)
    annotated = args.annotated or args.config.resolve().parent / "camera-check.png"
    from rig_daq.commissioning import commission  # the drivers and their libraries: when `check` runs

    findings = commission(config, data_dir, args.seconds, annotated)
    if args.json:
        emit_json({"devices": [f.as_dict() for f in findings]})
    else:
        for f in findings:
            print(f"{'!' if f.warning else '✓' if f.ok else '✗'} {f.name:<22} {f.address}\n    {f.detail}" +
                  (f"\n    → {f.next_step}" if f.next_step else ""))
    return 0 if all(f.ok for f in findings) else 1

"""`rig-daq schema`: the run folder's description — each file's columns and run.json's keys."""

from __future__ import annotations

import argparse

from .output import emit_json, table


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("schema", help="describe the run folder: each file's columns, units and run.json",
                            description="The run folder's files, each column's unit, dtype, meaning and origin, "
                                        "and run.json's keys (rig_daq/schema.py).")
    p.add_argument("--json", action="store_true", help='print {"files": {…}, "run_json": {…}} as JSON')
    p.set_defaults(handler=_schema, prog=p.prog)


def _schema(args: argparse.Namespace) -> int:
    from rig_daq import schema  # its column names come from the drivers (python-can): loaded when asked

    if args.json:
        emit_json(schema.describe())
        return 0
    print(f"run folder schema, version {schema.SCHEMA_VERSION}")
    for name, f in schema.FILES.items():
        print(f"\n{name}: {f.description}, {f.rows}")
        print(table([(c.name, c.unit or "—", c.dtype, c.description) for c in f.columns],
                    header=("column", "unit", "dtype", "what it is")))
    print("\nrun.json")
    print(table([(key, d["type"], d["description"]) for key, d in schema.describe()["run_json"].items()],
                header=("key", "type", "what it is")))
    return 0

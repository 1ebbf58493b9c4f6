"""`rig-daq store rebuild|sync`, `rig-daq sql` and `rig-daq runs`: the store of every test of every rig."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .output import emit_json, table


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("store", help="the Parquet twins of finished runs, and publishing them to a store",
                            description="rebuild: make every finished run's Parquet twins anew from its CSVs. "
                                        "sync: publish every finished run of DIR that the store lacks.")
    actions = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    r = actions.add_parser("rebuild", help="make the Parquet twins anew from the CSVs")
    r.add_argument("dir", type=Path, metavar="DIR", help="a data folder or a store")
    r.set_defaults(handler=_rebuild, prog=r.prog)
    s = actions.add_parser("sync", help="publish what the store lacks")
    s.add_argument("dir", type=Path, metavar="DIR", help="the rig's data folder")
    s.add_argument("--store", type=Path, required=True, metavar="ROOT", help="the lab's store")
    s.set_defaults(handler=_sync, prog=s.prog)

    q = commands.add_parser("sql", help="one SELECT over every stored run (DuckDB)",
                            description="Views: runs (one row per run), plc, thermocouples, loadcell, thermal, "
                                        "events (each with rig and run_id). Read-only: one SELECT.")
    q.add_argument("query", metavar="QUERY")
    _stores(q)
    q.add_argument("--json", action="store_true", help="a list of row objects")
    q.set_defaults(handler=_sql, prog=q.prog)

    runs = commands.add_parser("runs", help="the stored runs, newest first")
    _stores(runs)
    runs.add_argument("--where", metavar="SQL", help="a condition on the runs view, e.g. \"wheel = 'dual-steel'\"")
    runs.add_argument("--json", action="store_true")
    runs.set_defaults(handler=_runs, prog=runs.prog)


def _stores(p: argparse.ArgumentParser) -> None:
    p.add_argument("--store", type=Path, action="append", default=[], metavar="DIR",
                   help="a store or a rig's data folder (repeatable; default: ./runs)")


def _catalog(args: argparse.Namespace):   # noqa: ANN202 (a Catalog, imported late: DuckDB only when asked for)
    from rig_daq.store.catalog import Catalog

    return Catalog(args.store or [Path("runs")])


def _query(args: argparse.Namespace, sql: str) -> tuple[list[str], list[list]]:
    from rig_daq.store.catalog import QueryError

    with _catalog(args) as catalog:
        try:
            result = catalog.query(sql)
        except QueryError as exc:
            raise ValueError(str(exc)) from None
    for warning in result.warnings:
        print(f"{args.prog}: warning: {warning}", file=sys.stderr)
    return result.columns, result.rows


def _emit(args: argparse.Namespace, columns: list[str], rows: list[list]) -> None:
    if args.json:
        emit_json([dict(zip(columns, row, strict=True)) for row in rows])
    elif rows:
        print(table([["—" if v is None else v for v in row] for row in rows], header=columns))
    else:
        print("(no rows)")


def _sql(args: argparse.Namespace) -> int:
    columns, rows = _query(args, args.query)
    _emit(args, columns, rows)
    return 0


def _runs(args: argparse.Namespace) -> int:
    from rig_daq.store.catalog import LISTED, RunsQuery

    sql, _ = RunsQuery(where=args.where, columns=None if args.json else LISTED).sql()
    names, rows = _query(args, sql)
    _emit(args, names, rows)
    return 0


def _rebuild(args: argparse.Namespace) -> int:
    from rig_daq.store import rebuild

    if not args.dir.is_dir():
        raise ValueError(f"{args.dir} is not a folder")
    count, problems = rebuild(args.dir, lambda text: print(text, file=sys.stderr))
    for text in problems:
        print(f"{args.prog}: {text}", file=sys.stderr)
    print(f"{count} runs' Parquet twins made anew in {args.dir}" + (f"; {len(problems)} refused" if problems else ""))
    return 1 if problems else 0


def _sync(args: argparse.Namespace) -> int:
    from rig_daq.store import sync

    if not args.dir.is_dir():
        raise ValueError(f"{args.dir} is not a folder")
    from rig_daq.plan.file import publish_plans

    done, problems = sync(args.dir, args.store, lambda text: print(text, file=sys.stderr))
    problems += publish_plans(args.dir, args.store)   # the test plans go with the runs
    for text in problems:
        print(f"{args.prog}: not published: {text}", file=sys.stderr)
    print(f"{len(done)} runs published to {args.store}" + (f"; {len(problems)} not" if problems else ""))
    return 1 if problems else 0

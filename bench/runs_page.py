"""A page of the dashboard's Runs view over a store of thousands of runs: the catalog's query as the
service makes it (filter, sort on a key figure, page of 50, total), cold and warm, against DuckDB
reading every run.parquet for each query (what each page cost before the rows were held), in the
same run.

    python bench/runs_page.py [--runs 2000]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import duckdb
import pyarrow as pa
import pyarrow.parquet as pq
from _timing import machine

from rig_daq.record import read_meta
from rig_daq.runfolder import write_meta
from rig_daq.schema import FILES, Setpoints
from rig_daq.store import settle
from rig_daq.store.catalog import Catalog, catalog_filters
from rig_daq.store.twins import RUN_SCHEMA, twin_name
from rig_testdata.synth import synthesize_run

PAGE = "ORDER BY shoe_max_c DESC NULLS LAST, run_id LIMIT 50 OFFSET 100"


def store(root: Path, n: int) -> None:
    """``n`` runs: one short synthetic run's files hard-linked, each with its own run.json and row."""
    base = synthesize_run(root / "_base", "dual-steel", 2000, free_roll_h=0.1, braking_h=0.2, step_s=60, rig="lab")
    settle(base, None)
    meta, row = read_meta(base), pq.read_table(base / "run.parquet").to_pylist()[0]
    for i in range(n):
        folder = root / "lab" / f"run-{i:05d}"
        folder.mkdir(parents=True)
        for name in FILES:
            for file in (name, twin_name(name)):
                os.link(base / file, folder / file)
        wheel, power = ("dual-steel", "single-aluminium")[i % 2], 1000.0 + 500 * (i % 7)
        write_meta(folder, replace(meta, id=folder.name, wheel=wheel, setpoints=Setpoints(braking_power_w=power)))
        pq.write_table(pa.Table.from_pylist([{**row, "run_id": folder.name, "wheel": wheel, "braking_power_w": power,
                                              "shoe_max_c": row["shoe_max_c"] + i % 97}], schema=RUN_SCHEMA),
                       folder / "run.parquet")


def page_now(root: Path) -> float:
    started = time.perf_counter()
    where, params = catalog_filters(wheel="dual-steel")
    with Catalog([root / "lab"]) as catalog:
        catalog.query(f"SELECT * EXCLUDE (folder), count(*) OVER () AS total FROM runs {where} {PAGE}", params)
    return time.perf_counter() - started


def page_reading_every_file(root: Path) -> float:
    started = time.perf_counter()
    files = sorted(str(p) for p in (root / "lab").glob("*/run.parquet"))
    with duckdb.connect() as con:
        con.execute("SELECT *, count(*) OVER () AS total FROM read_parquet(?, union_by_name = true) "
                    f"WHERE wheel = 'dual-steel' {PAGE}", [files]).fetchall()
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=2000)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        store(root, args.runs)
        cold = page_now(root)
        warm = statistics.median(page_now(root) for _ in range(5))
        peer = statistics.median(page_reading_every_file(root) for _ in range(5))
    print(f"machine: {machine()}\nstore: {args.runs} runs; a Runs page (wheel filter, sorted on shoe maximum, 50 rows, "
          f"total)")
    print(f"first page after the service starts (every row read):  {cold * 1000:7.0f} ms")
    print(f"every page after it (rows held, files stat'ed):        {warm * 1000:7.0f} ms")
    print(f"DuckDB reading every run.parquet per page (peer):      {peer * 1000:7.0f} ms   "
          f"→ held rows {peer / warm:.1f}× faster")


if __name__ == "__main__":
    main()

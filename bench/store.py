"""The store at a lab's scale: N synthetic 8 h runs over R rigs published to one store, then the
cross-run question "maximum shoe temperature and time to the tyre limit per run, by wheel and
power" answered by DuckDB over the store against pandas reading the CSVs, in the same run, and one
stream read across all runs by Dask.

Prints the machine; publish time per run; size on disk of the Parquet twins against the CSVs; the
query's time both ways and their ratio (goal ≥ 50× and ≤ 1 s on 2 cores); Dask's read.

    python bench/store.py [--runs 500] [--rigs 4] [--step-s 10] [--keep DIR]

The runs come from rig_testdata.synth (the plant and its sensors, rows every --step-s of
simulated time): 16 data sets (4 wheels × 4 braking powers, 4 h free roll + 4 h braking) copied
into N run folders with their own ids and rigs, so that writing them takes minutes, not hours.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import pandas as pd
from _timing import machine

from rig_daq.store import publish, write_twins
from rig_daq.store.catalog import Catalog
from rig_testdata.synth import synthesize_run

WHEELS = ("dual-steel", "dual-aluminium", "single-steel", "single-aluminium")
POWERS = (1000.0, 2000.0, 3000.0, 4000.0)
TYRE_LIMIT_C = 80.0
# the question asked of the runs' key figures (each run's row, made when it was published) …
FIGURES = """
SELECT wheel, braking_power_w, rig, run_id, shoe_max_c, tyre_limit_reached_after_brake_on_s AS to_tyre_limit_s
FROM runs ORDER BY wheel, braking_power_w, rig, run_id
"""
# … and of the streams themselves, every sample of every run
QUERY = f"""
SELECT r.wheel, r.braking_power_w, r.rig, r.run_id, s.shoe_max_c, t.tyre_limit_at_s - r.brake_on_t_s AS to_tyre_limit_s
FROM runs r
JOIN (SELECT rig, run_id, max(shoe_c) AS shoe_max_c FROM thermocouples GROUP BY ALL) s USING (rig, run_id)
LEFT JOIN (SELECT rig, run_id, min(t_s) AS tyre_limit_at_s FROM thermal WHERE tyre_avg_c > {TYRE_LIMIT_C}
           GROUP BY ALL) t USING (rig, run_id)
ORDER BY r.wheel, r.braking_power_w, r.rig, r.run_id
"""


def pandas_answer(folders: list[Path]) -> pd.DataFrame:
    """The same question the way it was asked before the store: every run's CSVs read by pandas."""
    rows = []
    for folder in folders:
        meta = json.loads((folder / "run.json").read_text())
        tcs = pd.read_csv(folder / "thermocouples.csv", usecols=["shoe_c"])
        thermal = pd.read_csv(folder / "thermal.csv", usecols=["t_s", "tyre_avg_c"])
        plc = pd.read_csv(folder / "plc.csv", usecols=["t_s", "phase"])
        brake_on = plc.loc[plc["phase"] == "braking", "t_s"].min()
        over = thermal.loc[thermal["tyre_avg_c"] > TYRE_LIMIT_C, "t_s"]
        rows.append({"wheel": meta["wheel"], "braking_power_w": meta["setpoints"]["braking_power_w"],
                     "rig": meta["rig"], "run_id": meta["id"], "shoe_max_c": tcs["shoe_c"].max(),
                     "to_tyre_limit_s": over.min() - brake_on if len(over) else None})
    return pd.DataFrame(rows).sort_values(["wheel", "braking_power_w", "rig", "run_id"]).reset_index(drop=True)


def make_runs(scratch: Path, n: int, rigs: int, step_s: float) -> list[Path]:
    templates = scratch / "templates"
    made = [synthesize_run(templates, w, p, free_roll_h=4.0, braking_h=4.0, step_s=step_s, seed=i, rig="template")
            for i, (w, p) in enumerate((w, p) for w in WHEELS for p in POWERS)]
    folders = []
    for k in range(n):
        rig = f"R{k % rigs + 1}"
        source = made[k % len(made)]
        folder = scratch / f"pc-{rig}" / f"2026{k // 100 + 1:02d}{k % 28 + 1:02d}T080000Z-{rig}-{k:04d}"
        shutil.copytree(source, folder, ignore=shutil.ignore_patterns("*.parquet"))
        meta = json.loads((folder / "run.json").read_text())
        meta.update(id=folder.name, rig=rig, started_utc=f"{folder.name[:4]}-{folder.name[4:6]}-"
                                                         f"{folder.name[6:8]}T08:00:00.000Z")
        (folder / "run.json").write_text(json.dumps(meta, indent=2))
        folders.append(folder)
    return folders


def size(paths: list[Path], pattern: str) -> int:
    return sum(p.stat().st_size for folder in paths for p in folder.glob(pattern))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=500)
    parser.add_argument("--rigs", type=int, default=4)
    parser.add_argument("--step-s", type=float, default=10.0, help="simulated seconds between rows")
    parser.add_argument("--keep", type=Path, help="build the store here and keep it")
    args = parser.parse_args()
    print(f"machine: {machine()}")
    with tempfile.TemporaryDirectory(prefix="rig-daq-store-") as tmp:
        scratch = args.keep or Path(tmp)
        started = time.perf_counter()
        folders = make_runs(scratch, args.runs, args.rigs, args.step_s)
        print(f"{len(folders)} runs of 8 h over {args.rigs} rigs written in {time.perf_counter() - started:.0f} s "
              f"({len(pd.read_csv(folders[0] / 'thermocouples.csv'))} thermocouple rows each)")
        store = scratch / "store"
        store.mkdir()
        twins, copies = [], []
        for folder in folders:
            t0 = time.perf_counter()
            write_twins(folder)
            t1 = time.perf_counter()
            publish(folder, store)
            twins.append(t1 - t0)
            copies.append(time.perf_counter() - t1)
        print(f"publish per run: twins made and checked {statistics.median(twins) * 1e3:.0f} ms, copied into the "
              f"store {statistics.median(copies) * 1e3:.0f} ms (medians)")
        csv, parquet = size(folders, "*.csv"), size(folders, "*.parquet")
        print(f"on disk: CSVs {csv / 1e6:.1f} MB, Parquet twins {parquet / 1e6:.1f} MB ({parquet / csv:.2f}× the CSVs)")

        t0 = time.perf_counter()
        baseline = pandas_answer(folders)
        pandas_s = time.perf_counter() - t0
        for name, sql in (("the runs' key figures", FIGURES), ("every sample of the streams", QUERY)):
            times = []
            for _ in range(3):
                t0 = time.perf_counter()
                with Catalog([store]) as catalog:
                    result = catalog.query(sql)
                times.append(time.perf_counter() - t0)
            duck_s = statistics.median(times)
            answer = pd.DataFrame(result.rows, columns=result.columns)
            same = (answer[["rig", "run_id"]].equals(baseline[["rig", "run_id"]])
                    and (answer["shoe_max_c"] - baseline["shoe_max_c"]).abs().max() == 0.0
                    and answer["to_tyre_limit_s"].fillna(-1).equals(baseline["to_tyre_limit_s"].fillna(-1)))
            print(f"'max shoe and time to the tyre limit per run' over {len(answer)} runs: pandas reading the CSVs "
                  f"{pandas_s:.2f} s; DuckDB over {name} {duck_s:.3f} s (median of 3, the views made each time) → "
                  f"{pandas_s / duck_s:.0f}× (goal ≥ 50×, ≤ 1 s); the same answer: {same}")
        by = answer.groupby(["wheel", "braking_power_w"]).agg(
            runs=("run_id", "count"), shoe_max_c=("shoe_max_c", "max"), to_tyre_limit_h=("to_tyre_limit_s", "min"))
        by["to_tyre_limit_h"] = by["to_tyre_limit_h"] / 3600
        print(by.round(2).to_string())

        import dask.dataframe as dd

        t0 = time.perf_counter()
        frame = dd.read_parquet(sorted(str(p) for p in store.glob("rig=*/*/thermocouples.parquet")),
                                columns=["rig", "run_id", "shoe_c"])
        per_rig = frame.groupby("rig")["shoe_c"].max().compute()
        print(f"Dask: thermocouples of all {len(folders)} runs ({len(frame):,} rows) read from the store, max shoe "
              f"per rig {per_rig.round(1).to_dict()}, in {time.perf_counter() - t0:.2f} s")


if __name__ == "__main__":
    main()

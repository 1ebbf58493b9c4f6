"""The compare view in headless Chromium: 20 runs of 8 h (4 h free roll + 4 h braking, thermocouples at
10 Hz) on one plot, from the link to drawn (the server's thinning, the answer, the draw), against
one run compared and one run's own page in the same run. Target: 20 runs within 1 s.

    python bench/compare.py [--run RUN_DIR] [--runs 20]   # default: `rig-daq run --sim` makes the 8 h run first
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import httpx
from _timing import machine, until, wait_for_health
from export import simulated_run

from plc_sim.harness import free_port
from rig_daq.record import read_meta
from rig_daq.runfolder import write_meta
from rig_daq.schema import FILES
from rig_daq.store import write_twins

TOKEN = "bench-token-0123456789"


def clones(run: Path, data: Path, n: int) -> list[str]:
    """``n`` runs in ``data``: the run's CSVs hard-linked, its run.json with a new id, twins made anew."""
    ids = []
    meta = read_meta(run)
    for i in range(n):
        run_id = f"{run.name}-{i:02d}"
        folder = data / run_id
        folder.mkdir(parents=True)
        for name in FILES:
            os.link(run / name, folder / name)
        write_meta(folder, replace(meta, id=run_id))
        write_twins(folder)
        ids.append(run_id)
    return ids


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, help="an existing finished 8 h run folder")
    parser.add_argument("--runs", type=int, default=20)
    args = parser.parse_args()
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        run = args.run or simulated_run(work / "made")
        ids = clones(run, work / "runs", args.runs)
        port = free_port()
        base = f"http://127.0.0.1:{port}"
        server = subprocess.Popen([sys.executable, "-m", "rig_daq", "serve", "--sim", "--port", str(port),
                                   "--data-dir", str(work / "runs")], env={**os.environ, "RIG_DAQ_TOKEN": TOKEN},
                                  stdout=subprocess.DEVNULL)
        try:
            wait_for_health(httpx.Client(base_url=base, timeout=10))
            with sync_playwright() as p:
                chromium = p.chromium.launch(executable_path=shutil.which("chromium"), args=["--no-sandbox"])
                page = chromium.new_context(viewport={"width": 1400, "height": 1000}).new_page()
                page.goto(f"{base}/#token={TOKEN}")
                page.wait_for_selector("#start-form select option", state="attached")
                figures = {}
                for label, chosen in ((f"compare {len(ids)} runs", ids), ("compare 1 run", ids[:1])):
                    totals = []
                    for _ in range(3):
                        page.goto(f"{base}/?compare={','.join(chosen)}")
                        until(page, f"window.rigStats.compare && window.rigStats.compare.runs === {len(chosen)}")
                        totals.append(page.evaluate("window.rigStats.compare"))
                    figures[label] = {k: statistics.median(t[k] for t in totals) for k in ("fetchMs", "drawMs",
                                                                                             "totalMs")}
                draws = []
                for _ in range(3):   # the baseline: one run's own page, first draw from navigation start
                    page.goto(f"{base}/#run={ids[0]}")
                    page.reload()
                    until(page, "window.rigStats.firstDraw !== null")
                    draws.append(page.evaluate("window.rigStats.firstDraw"))
                chromium.close()
        finally:
            server.terminate()
            server.wait(timeout=60)
    print(f"machine: {machine()}\n8 h run: {run.name}, cloned {len(ids)}×")
    print(f"{'view':<22} {'answer ms':>10} {'draw ms':>8} {'total ms':>9}")
    for label, f in figures.items():
        print(f"{label:<22} {f['fetchMs']:10.0f} {f['drawMs']:8.0f} {f['totalMs']:9.0f}")
    baseline = statistics.median(draws)
    many = figures[f"compare {len(ids)} runs"]["totalMs"]
    print(f"one run's page, first draw from navigation (baseline): {baseline:.0f} ms; compare of {len(ids)} runs: "
          f"{many / baseline:.2f}× it; target ≤ 1000 ms: {'met' if many <= 1000 else 'NOT met'}")


if __name__ == "__main__":
    main()

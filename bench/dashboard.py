"""The dashboard in headless Chromium: first draw of a finished 8 h run, frame time and memory while following one.

Makes a finished 8 h run with `rig-daq run --sim`, serves it with `rig-daq serve --sim --speed S`,
then in Debian's Chromium (Playwright): (1) loads that run's page and reads when its plot was first
drawn (ms from navigation start; target ≤ 1 s); (2) starts a whole test from the API and follows
it on the live page, sampling the page's update time per drawn frame (target ≤ 16 ms) and the JS
heap (CDP Performance.getMetrics; target: flat) through the run.

    python bench/dashboard.py [--speed 200] [--hours 4]     (--hours: free roll and braking each)
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
from _timing import machine, until, wait_for_health

from plc_sim.harness import free_port

TOKEN = "bench-token-0123456789"


def rss_mb(pid: int) -> float:
    """A process's resident memory (Linux /proc), in MB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def heap_mb(cdp) -> float:
    """The JS heap still held after a garbage collection (what the page keeps, not its passing garbage)."""
    cdp.send("HeapProfiler.collectGarbage")
    metrics = {m["name"]: m["value"] for m in cdp.send("Performance.getMetrics")["metrics"]}
    return metrics["JSHeapUsedSize"] / 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speed", type=float, default=200.0)
    parser.add_argument("--hours", type=float, default=4.0, help="free roll and braking each, of the followed run")
    args = parser.parse_args()
    from playwright.sync_api import sync_playwright

    data = Path(tempfile.mkdtemp(prefix="rig-daq-dashboard-"))
    started = time.monotonic()
    subprocess.run([sys.executable, "-m", "rig_daq", "run", "--sim", "--wheel", "dual-steel", "--power", "2500",
                    "--out", str(data), "--quiet"], check=True, stdout=subprocess.DEVNULL)
    finished_id = next(p.name for p in data.iterdir() if (p / "run.json").exists())
    print(f"finished 8 h run made in {time.monotonic() - started:.0f} s: {finished_id}")
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    server = subprocess.Popen([sys.executable, "-m", "rig_daq", "serve", "--sim", "--speed", str(args.speed),
                               "--port", str(port), "--data-dir", str(data)],
                              env={**os.environ, "RIG_DAQ_TOKEN": TOKEN}, stdout=subprocess.DEVNULL)
    api = httpx.Client(base_url=base, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=60)
    try:
        wait_for_health(api)
        with sync_playwright() as p:
            chromium = p.chromium.launch(executable_path=shutil.which("chromium"), args=["--no-sandbox"])
            page = chromium.new_context(viewport={"width": 1400, "height": 1000}).new_page()
            page.goto(f"{base}/#token={TOKEN}")                 # logs in for this tab's session
            page.wait_for_selector("#start-form select option", state="attached")
            draws = []
            for _ in range(3):
                page.goto(f"{base}/#run={finished_id}")
                page.reload()                                    # a whole page load, straight to the run
                until(page, "window.rigStats.firstDraw !== null", 30)
                draws.append(page.evaluate("window.rigStats.firstDraw"))
            rows, max_rows = page.evaluate("[window.rigStats.rows, window.rigStats.maxRows]")
            print(f"first draw of the finished 8 h run: {draws[0]:.0f} ms from navigation start the first time (the "
                  f"server reads the CSVs), then {draws[1]:.0f} and {draws[2]:.0f} ms; {rows} rows a series; "
                  f"target ≤ 1000 ms")

            page.goto(f"{base}/")
            page.wait_for_selector("#start-form select option", state="attached")
            cdp = page.context.new_cdp_session(page)
            cdp.send("Performance.enable")
            run_id = api.post("/runs", json={"wheel": "single-aluminium", "braking_power_w": 2500,
                                              "free_roll_h": args.hours, "braking_h": args.hours}).json()["id"]
            samples, frames, wall0 = [(0.0, heap_mb(cdp), 0)], [], time.monotonic()
            server_before = rss_mb(server.pid)
            while api.get(f"/runs/{run_id}").json()["outcome"] == "running":
                time.sleep(2.0)
                stats = page.evaluate("(() => { const s = window.rigStats; const f = s.frameMs.splice(0); "
                                      "return {rows: s.rows, frames: s.frames, f}; })()")
                frames.extend(stats["f"])
                samples.append((time.monotonic() - wall0, heap_mb(cdp), stats["rows"]))
            server_after = rss_mb(server.pid)   # the run's items are still held: the service's cost of one run
            chromium.close()
    finally:
        server.terminate()
        server.wait(timeout=60)
    frames.sort()
    p50, p99 = statistics.median(frames), frames[int(0.99 * (len(frames) - 1))]
    wall = samples[-1][0]
    print(f"following {run_id} ({2 * args.hours:g} h at ×{args.speed:g}, {wall:.0f} s): {len(frames)} frames drawn, "
          f"update per frame p50 {p50:.1f} ms, p99 {p99:.1f} ms, max {frames[-1]:.1f} ms "
          f"(p99 {p99 / 16.0:.2f}× the 16 ms frame budget)")
    third = max(len(samples) // 3, 1)
    heaps = [m for _, m, _ in samples]
    early, late = statistics.median(heaps[:third]), statistics.median(heaps[-third:])
    print(f"JS heap kept over the run (after GC): at the start {heaps[0]:.1f} MB, first third median {early:.1f} MB, "
          f"last third {late:.1f} MB (×{late / early:.2f}; max {max(heaps):.1f} MB); "
          f"plot rows at the end {samples[-1][2]} (thinned beyond {max_rows})")
    print(f"service resident memory: {server_before:.0f} MB before the followed run, {server_after:.0f} MB at its "
          f"end (+{server_after - server_before:.0f} MB: the run's items kept for late subscribers, and the rest)")
    print(f"machine: {machine()}")


if __name__ == "__main__":
    main()

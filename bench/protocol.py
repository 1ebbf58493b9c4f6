"""Wall time and memory of the full alpine-braking test (4 h free roll + 4 h braking) on the
lockstep simulator at full sample rates (thermocouples 10 Hz, PLC and load cell 1 Hz, camera 30 s),
every value over the real sockets and bus.

Prints the wall time, the speed against real time (target ≥ 960×, i.e. ≤ 30 s), and the resident
memory each simulated hour (target: flat).

    python bench/protocol.py [--wheel dual-steel] [--power 2500] [--hours-each 4]
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path

from rig_daq.acquisition import simulated_rig
from rig_daq.protocol import AlpineTest, TestRequest


def rss_mb() -> float:
    with open("/proc/self/statm") as handle:
        return int(handle.read().split()[1]) * resource.getpagesize() / 2**20


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--wheel", default="dual-steel")
    parser.add_argument("--power", type=float, default=2500.0)
    parser.add_argument("--hours-each", type=float, default=4.0)
    parser.add_argument("--in-process", action="store_true",
                        help="the simulator on the service's own thread (default: its own process)")
    args = parser.parse_args()
    memory: list[tuple[float, float]] = []

    def progress(status: dict) -> None:
        if not memory or status["t_s"] - memory[-1][0] >= 3600:
            memory.append((status["t_s"], rss_mb()))

    with tempfile.TemporaryDirectory() as data, simulated_rig(wheel=args.wheel, process=not args.in_process) as io:
        test = AlpineTest(io, TestRequest(args.wheel, args.power, args.hours_each, args.hours_each), data,
                          progress=progress)
        start = time.perf_counter()
        meta = test.run()
        wall = time.perf_counter() - start
        simulated = test.t
        folder = Path(data) / meta["id"]
        sizes = {p.name: p.stat().st_size for p in folder.glob("*.csv")}
        images = len(list((folder / "camera").glob("*.jpg")))
    print(f"outcome {meta['outcome']}  simulated {simulated / 3600:.2f} h  wall {wall:.1f} s  "
          f"→ {simulated / wall:.0f}× real time (target ≥ 960×, wall ≤ 30 s)")
    print(f"per 0.1 s tick: {wall / test._tick_count * 1e6:.0f} µs over {test._tick_count} ticks")
    print("resident memory by simulated hour: " + ", ".join(f"{t / 3600:.0f} h {mb:.0f} MB" for t, mb in memory))
    growth = memory[-1][1] - memory[1][1] if len(memory) > 2 else 0.0
    print(f"growth after the first hour: {growth:+.1f} MB; peak RSS "
          f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")
    print("files: " + ", ".join(f"{k} {v / 1e6:.1f} MB" for k, v in sorted(sizes.items())) + f", {images} images")


if __name__ == "__main__":
    main()

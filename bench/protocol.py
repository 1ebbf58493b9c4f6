"""Wall time and memory of the full alpine-braking test (4 h free roll + 4 h braking) on the
simulated clock at full sample rates (thermocouples 10 Hz, PLC and load cell 1 Hz, camera 30 s),
every value over the real sockets and bus — as `rig-daq run --sim` runs it: the simulator in
processes of its own (scan loop; S7 and Modbus servers), `--in-process` for the single-thread one.

Prints the wall time, the speed against real time (target ≥ 960×, i.e. ≤ 30 s), the resident
memory of each process every simulated hour (target: flat), and the bare-wire floor measured in
the same run (bench/wire_floor.py: the test's count of S7 writes and reads, Modbus reads and CAN
frames through the same libraries, nothing else) with the test's wall time as a ratio of it
(goal ≤ 1.5×).

    python bench/protocol.py [--wheel dual-steel] [--power 2500] [--hours-each 4] [--in-process]
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path

from wire_floor import measure as wire_floor

from rig_daq.protocol import AlpineTest, TestRequest
from rig_daq.rig.simulated import simulated_rig


def rss_mb(pid: int | str = "self") -> float:
    with open(f"/proc/{pid}/statm") as handle:
        return int(handle.read().split()[1]) * resource.getpagesize() / 2**20


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--wheel", default="dual-steel")
    parser.add_argument("--power", type=float, default=2500.0)
    parser.add_argument("--hours-each", type=float, default=4.0)
    parser.add_argument("--in-process", action="store_true",
                        help="the simulator on the service's own thread (default: processes of its own)")
    args = parser.parse_args()
    memory: list[tuple[float, dict[str, float]]] = []

    with tempfile.TemporaryDirectory() as data, simulated_rig(wheel=args.wheel, process=not args.in_process) as io:
        pids = {"service": "self", **(io.simulator.pids() if hasattr(io.simulator, "pids") else {})}

        def progress(status: dict) -> None:
            if not memory or status["t_s"] - memory[-1][0] >= 3600:
                memory.append((status["t_s"], {name: rss_mb(pid) for name, pid in pids.items()}))

        test = AlpineTest(io, TestRequest(args.wheel, args.power, args.hours_each, args.hours_each), data,
                          progress=progress)
        start, cpu_start = time.perf_counter(), time.thread_time()
        meta = test.run()
        wall, cpu = time.perf_counter() - start, time.thread_time() - cpu_start
        scans = io.simulator.scan_work()
        memory.append((test.t, {name: rss_mb(pid) for name, pid in pids.items()}))
        simulated = test.t
        folder = Path(data) / meta["id"]
        sizes = {p.name: p.stat().st_size for p in folder.glob("*.csv")}
        images = len(list((folder / "camera").glob("*.jpg")))
        counts = (io.plc.requests["write"], io.plc.requests["read"], io.loadcell.requests, io.thermocouples.frames)
    print(f"outcome {meta['outcome']}  simulated {simulated / 3600:.2f} h  wall {wall:.1f} s  "
          f"→ {simulated / wall:.0f}× real time (target ≥ 960×, wall ≤ 30 s)")
    ticks = test._tick_count
    print(f"per 0.1 s tick: {wall / ticks * 1e6:.0f} µs over {ticks} ticks; the test's thread computed "
          f"{cpu:.1f} s of it ({cpu / ticks * 1e6:.0f} µs a tick, system calls included) and waited "
          f"{wall - cpu:.1f} s (for the servers' answers and the simulator)")
    busy = scans["busy_s"]
    print(f"the simulator's scan loop was busy {busy:.1f} s ({busy / scans['scans'] * 1e6:.0f} µs a scan over "
          f"{scans['scans']:.0f} scans): the test cannot be faster than that")
    for name in pids:
        series = [mb[name] for _, mb in memory]
        print(f"resident memory of the {name} by simulated hour (MB): " + " ".join(f"{v:.0f}" for v in series)
              + f"; growth after the first hour {series[-1] - series[min(1, len(series) - 1)]:+.1f} MB")
    print(f"total resident at the end: {sum(memory[-1][1].values()):.0f} MB; peak RSS of the service "
          f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")
    print("files: " + ", ".join(f"{k} {v / 1e6:.1f} MB" for k, v in sorted(sizes.items())) + f", {images} images")
    if args.in_process:
        return
    floor = wire_floor(*counts)
    print(f"bare-wire floor, same run: {counts[0]} S7 writes, {counts[1]} S7 reads, {counts[2]} Modbus reads, "
          f"{counts[3]} CAN frames through the same libraries alone: {floor:.1f} s; the test took "
          f"{wall / floor:.2f}× that (goal ≤ 1.5×); the scan loop alone was {busy / floor:.2f}× it")


if __name__ == "__main__":
    main()

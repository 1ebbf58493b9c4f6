"""The process simulator while the service's clock stands still (between two tests, a service stalled
on its disk): the scan loop's CPU over that time, and how long the service's first tick after it waits.

    python bench/still_clock.py [--still-s 5] [--rounds 20]
    python bench/against.py 6632e1d --pattern "still ([0-9.]+) CPU-s" -- still_clock.py   # against its naps

Prints "still X CPU-s in S s" (the scan loop's own CPU, psutil) and the first tick's wait after each of
``--rounds`` stillnesses of 0.1 s (median and most, ms), then the machine.
"""

from __future__ import annotations

import argparse
import statistics
import time

import psutil
from _timing import machine

from rig_daq.rig.simulated import simulated_rig


def cpu_s(pid: int) -> float:
    return sum(psutil.Process(pid).cpu_times()[:2])   # user + system


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--still-s", type=float, default=5.0)
    parser.add_argument("--rounds", type=int, default=20)
    args = parser.parse_args()
    with simulated_rig(wheel="dual-steel", process=True) as io:
        clock, scan_loop = io.clock, io.simulator
        for _ in range(20):
            clock.sleep(0.1)
        pid = scan_loop.pids()["scan loop"]
        time.sleep(0.2)   # past the stretch in which it still naps
        before = cpu_s(pid)
        time.sleep(args.still_s)
        still = cpu_s(pid) - before
        waits = []
        for _ in range(args.rounds):
            for _ in range(5):
                clock.sleep(0.1)
            time.sleep(0.1)
            start = time.perf_counter()
            clock.sleep(0.1)
            waits.append((time.perf_counter() - start) * 1000)
    print(f"still {still:.2f} CPU-s in {args.still_s:g} s (the scan loop's own)")
    print(f"first tick after 0.1 s still: median {statistics.median(waits):.2f} ms, most {max(waits):.2f} ms "
          f"({args.rounds} rounds)")
    print(machine())


if __name__ == "__main__":
    main()

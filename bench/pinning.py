"""The simulator's CPU pinning under a parallel test suite: two simulated tests at once (as two
pytest-xdist workers run them on two cores), with the simulator pinned as it is by default (each
test's service thread and servers on the first CPU, its scan loop on the last) and unpinned (the
kernel places every process), then one test alone as the baseline. Prints each layout's wall time.

    python bench/pinning.py [--hours 1.0] [--rounds 1]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time

from _timing import machine

# one simulated test in a process of its own; ``pin`` False swaps in "no CPU" for the simulator
RUN = """
import sys, tempfile
from pathlib import Path
import plc_sim.remote as remote
if sys.argv[1] == "0":
    remote._cpus = lambda pin: (None, None)
from rig_daq.protocol import AlpineTest, TestRequest
from rig_daq.rig.simulated import simulated_rig
hours = float(sys.argv[2])
with simulated_rig(wheel="dual-steel", process=True) as io:
    AlpineTest(io, TestRequest("dual-steel", 2500, hours / 2, hours / 2), Path(tempfile.mkdtemp())).run()
"""


def tests_at_once(n: int, pin: bool, hours: float) -> float:
    """Wall time of ``n`` simulated tests of ``hours`` started together."""
    started = time.perf_counter()
    procs = [subprocess.Popen([sys.executable, "-c", RUN, "1" if pin else "0", str(hours)]) for _ in range(n)]
    for proc in procs:
        if proc.wait(timeout=3600) != 0:
            raise SystemExit(f"a simulated test failed ({proc.returncode})")
    return time.perf_counter() - started


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=float, default=1.0, help="each test's free roll + braking")
    parser.add_argument("--rounds", type=int, default=1)
    args = parser.parse_args()
    print(f"machine: {machine()}; {args.hours:g} h tests, {args.rounds} round(s), median wall time")
    with tempfile.TemporaryDirectory():
        layouts = {"one alone, pinned": (1, True), "two at once, pinned": (2, True),
                   "two at once, unpinned": (2, False), "one alone, unpinned": (1, False)}
        times = {name: statistics.median(tests_at_once(n, pin, args.hours) for _ in range(args.rounds))
                 for name, (n, pin) in layouts.items()}
    alone = times["one alone, pinned"]
    for name, wall in times.items():
        print(f"  {name:<24} {wall:6.1f} s   {wall / alone:4.2f}× one alone, pinned")
    ratio = times["two at once, unpinned"] / times["two at once, pinned"]
    print(f"two at once: unpinned takes {ratio:.2f}× the pinned time")
    return 0


if __name__ == "__main__":
    sys.exit(main())

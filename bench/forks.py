"""What the product's worker processes cost to start: the catalog's query worker and the service's test
process, forked from the fork server (rig_daq.forks) against a fresh interpreter each (as where a
platform has no fork server). Each start's CPU is the new process's own until it answered (from /proc)
plus the fork server's for the fork; the first start, which starts the fork server, is shown apart.

    python bench/forks.py [--starts 5]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys

from _timing import machine

# one mode's starts, in a process of its own (a fork server, once started, serves the process's life)
STARTS = """
import json, multiprocessing, os, sys, time
if sys.argv[1] == "fresh":
    multiprocessing.get_all_start_methods = lambda: ["spawn"]   # as on Windows: no fork server
from rig_daq.config import RigConfig
from rig_daq.service.messages import OpenRig
from rig_daq.service.worker import Worker
from rig_daq.store.query_pool import QueryPool

HZ = os.sysconf("SC_CLK_TCK")


def cpu_s(pid):
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / HZ


def parent(pid):
    return int(open(f"/proc/{pid}/status").read().split("PPid:")[1].split()[0])


def timed(start):
    '''(CPU-s, wall s) of one start: ``start()`` returns the new process's pid once it has answered.'''
    t = time.perf_counter()
    pid, stop = start()
    wall = time.perf_counter() - t
    own, server = cpu_s(pid), parent(pid)
    forked = server != os.getpid()
    spent = own + (cpu_s(server) - SERVER.get(server, 0.0) if forked else 0.0)
    if forked:
        SERVER[server] = cpu_s(server)
    stop()
    return spent, wall


SERVER = {}


def main():
    starts, out = int(sys.argv[2]), {"query": [], "test": []}
    pool = QueryPool()

    def query_worker():
        pool.query("bench", [], "SELECT 1")
        worker = pool._idle.pop()
        return worker.process.pid, worker.stop

    def test_process():
        worker = Worker(OpenRig("sim", RigConfig(), {"speed": 1.0, "process": True}))
        return worker.process.pid, worker.close

    for _ in range(starts + 1):
        out["query"].append(timed(query_worker))
        out["test"].append(timed(test_process))
    pool.close()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
"""


def one_mode(mode: str, starts: int) -> dict[str, list[list[float]]]:
    done = subprocess.run([sys.executable, "-c", STARTS, mode, str(starts)], capture_output=True, text=True,
                          timeout=1200)
    if done.returncode != 0:
        raise SystemExit(done.stderr[-3000:])
    return json.loads(done.stdout.splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=5, help="starts of each kind after the first")
    args = parser.parse_args()
    print(f"machine: {machine()}")
    modes = {mode: one_mode(mode, args.starts) for mode in ("forked", "fresh")}
    for kind, what in (("query", "query worker"), ("test", "test process")):
        cpu = {m: statistics.median(c for c, _ in runs[kind][1:]) for m, runs in modes.items()}
        wall = {m: statistics.median(w for _, w in runs[kind][1:]) for m, runs in modes.items()}
        for mode, runs in modes.items():
            first_cpu, first_wall = runs[kind][0]
            print(f"{what:13s} {mode:6s}: {cpu[mode]:5.2f} CPU-s, {wall[mode] * 1000:5.0f} ms a start "
                  f"(median of {args.starts}; the first {first_cpu:.2f} CPU-s, {first_wall * 1000:.0f} ms)")
        print(f"{what:13s} fresh / forked: {cpu['fresh'] / cpu['forked']:.1f}× the CPU, "
              f"{wall['fresh'] / wall['forked']:.1f}× the wall time")


if __name__ == "__main__":
    main()

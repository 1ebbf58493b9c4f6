"""Where the suite's CPU goes: the whole suite run serially, each test's busy CPU of the whole
machine (every process it starts, the kernel's work for it; from /proc/stat, Linux) and its wall
time, then the costliest tests, the costliest modules and the share of the costliest 20.

Serially, so that one test's CPU is not another's: the figures are what each test costs, and their
sum is what `-n 2` has to share over two cores (its wall time is about that sum / 2 / the cores'
use, 85–90 % here). A module-scoped fixture counts in the module's first test.

    python bench/suite_cpu.py [--top 30] [pytest arguments…, e.g. tests/protocol]
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
OUT = "SUITE_CPU_OUT"   # the plugin's file (one JSON line a test), set by main()


def busy_cpu_s() -> float:
    """Busy CPU-s of the whole machine since boot (user, nice, system, irq, softirq, steal)."""
    with open("/proc/stat") as stat:
        fields = stat.readline().split()
    return sum(int(fields[i]) for i in (1, 2, 3, 6, 7, 8)) / os.sysconf("SC_CLK_TCK")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None):
    """(the plugin, loaded in pytest with ``-p suite_cpu``) a test's set-up, call and teardown."""
    cpu, wall = busy_cpu_s(), time.monotonic()
    yield
    with open(os.environ[OUT], "a") as out:
        out.write(json.dumps({"test": item.nodeid, "cpu_s": busy_cpu_s() - cpu,
                              "wall_s": time.monotonic() - wall}) + "\n")


def main() -> None:
    from _timing import machine

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--top", type=int, default=30)
    args, pytest_args = parser.parse_known_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "tests.jsonl"
        env = {**os.environ, OUT: str(out),
               "PYTHONPATH": os.pathsep.join(filter(None, (str(Path(__file__).parent), os.environ.get("PYTHONPATH"))))}
        start, cpu = time.monotonic(), busy_cpu_s()
        done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "suite_cpu", *pytest_args], cwd=ROOT,
                              env=env, stdout=subprocess.DEVNULL)
        wall, cpu = time.monotonic() - start, busy_cpu_s() - cpu
        tests = [json.loads(line) for line in out.read_text().splitlines()] if out.exists() else []
    if not tests:
        raise SystemExit(f"pytest ran no test (exit {done.returncode})")
    total = sum(t["cpu_s"] for t in tests)
    print(f"{machine()}: {len(tests)} tests serially in {wall:.0f} s; busy {cpu:.0f} CPU-s in all, "
          f"{total:.0f} CPU-s in the tests (pytest exit {done.returncode})")
    tests.sort(key=lambda t: -t["cpu_s"])
    print(f"\nthe {args.top} costliest tests (CPU-s, wall s, running share of the tests' CPU):")
    running = 0.0
    for t in tests[:args.top]:
        running += t["cpu_s"]
        print(f"{t['cpu_s']:7.1f} {t['wall_s']:7.1f} {100 * running / total:5.1f} %  {t['test']}")
    modules: dict[str, list[float]] = collections.defaultdict(lambda: [0.0, 0])
    for t in tests:
        module = modules[t["test"].split("::")[0]]
        module[0] += t["cpu_s"]
        module[1] += 1
    print("\nthe costliest modules (CPU-s, tests):")
    for name, (spent, count) in sorted(modules.items(), key=lambda m: -m[1][0])[:args.top]:
        print(f"{spent:7.1f} {count:5d}  {name}")
    n = min(20, len(tests))
    top, rest = sum(t["cpu_s"] for t in tests[:n]), len(tests) - n
    print(f"\nthe costliest {n} tests: {top:.0f} CPU-s ({100 * top / total:.0f} %); the other {rest}: "
          f"{total - top:.0f} CPU-s, {(total - top) / max(rest, 1):.2f} CPU-s a test")


if __name__ == "__main__":
    main()

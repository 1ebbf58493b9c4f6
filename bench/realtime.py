"""A light service: at real-time pace (×1) for N minutes of braking, what the test's process
takes from the lab PC and how steady its clock is.

The simulator runs on the wall clock in processes of its own (plc_sim.process, ``realtime``);
the test runs at ×60 up to braking, then braking at ×1 for --minutes, then it is stopped. Over
the ×1 window it prints: the service's CPU (% of one core, goal ≤ 5 %), its resident memory at
the start and end, the heartbeat's period jitter p99 as the PLC received it on the wire (goal
≤ 20 ms, the watchdog allows 2 s), and the 10 Hz sample stamps' jitter p99 — each against the
same measure of a bare Python loop on the same clock in the same command (the floor).

    python bench/realtime.py [--minutes 10]
"""

from __future__ import annotations

import argparse
import csv
import resource
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "bench")]

from _timing import machine, percentile  # noqa: E402
from reaction import PACE, POWER_W, fast_when_stopping  # noqa: E402

from plc_sim import analyser  # noqa: E402
from rig_daq.protocol import AlpineTest, TestRequest  # noqa: E402
from rig_daq.protocol.phases import Phase  # noqa: E402
from rig_daq.protocol.request import MIN_PHASE_S  # noqa: E402
from rig_daq.rig.simulated import simulated_rig  # noqa: E402


def _cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def _rss_mb() -> float:
    with open("/proc/self/statm") as handle:
        return int(handle.read().split()[1]) * resource.getpagesize() / 2**20


def bare_loop(clock, seconds: float, period: float = 0.1) -> list[float]:  # noqa: ANN001 (a drivers.clock.Clock)
    """The floor: a loop that only sleeps to its 10 Hz deadlines on the same clock; its periods."""
    stamps, due = [clock.now()], clock.now()
    while stamps[-1] - stamps[0] < seconds:
        due += period
        clock.sleep(max(0.0, due - clock.now()))
        stamps.append(clock.now())
    return [b - a for a, b in zip(stamps, stamps[1:], strict=False)]


def jitter_ms(periods: list[float], nominal: float) -> float:
    return 1e3 * percentile([abs(p - nominal) for p in periods], 99)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="minutes of braking at ×1 (default 10)")
    args = parser.parse_args()
    window_s = args.minutes * 60
    with tempfile.TemporaryDirectory() as data, simulated_rig(speed=PACE, process=True, realtime=True) as io:
        sim, marks = io.simulator, {}

        def hook(test: AlpineTest) -> None:
            if fast_when_stopping(test, sim, PACE) or test.phase is not Phase.BRAKING:
                return
            if "start" not in marks:
                sim.pace.set(1.0)
                marks.update(start=time.monotonic(), t=test.t, cpu=_cpu_s(), rss=_rss_mb())
            elif time.monotonic() - marks["start"] >= window_s and "end" not in marks:
                marks.update(end=time.monotonic(), t_end=test.t, cpu_end=_cpu_s(), rss_end=_rss_mb())
                test.abort("bench/realtime.py: the window is over")

        request = TestRequest("dual-steel", POWER_W, MIN_PHASE_S / 3600, args.minutes / 60 + 0.1)
        meta = AlpineTest(io, request, data, hooks=[hook]).run()
        if "end" not in marks:
            raise SystemExit(f"the test ended before the window did: {meta['outcome']}: {meta.get('abort_reason')}")
        beats = [b for b in analyser.heartbeats(sim.call("command_log", marks["start"])) if b <= marks["end"]]
        with (Path(data) / meta["id"] / "thermocouples.csv").open() as handle:
            stamps = [t for r in csv.DictReader(handle) if marks["t"] <= (t := float(r["t_s"])) <= marks["t_end"]]
        sim.pace.set(1.0)
        floor = bare_loop(io.clock, min(60.0, window_s))
    wall = marks["end"] - marks["start"]
    cpu = 100 * (marks["cpu_end"] - marks["cpu"]) / wall
    heartbeat = jitter_ms([b - a for a, b in zip(beats, beats[1:], strict=False)], 1.0)
    samples = jitter_ms([b - a for a, b in zip(stamps, stamps[1:], strict=False)], 0.1)
    print(f"{args.minutes:g} min of braking at ×1 ({len(stamps)} thermocouple rows, {len(beats)} heartbeats), "
          f"{machine()}")
    print(f"service CPU {cpu:.2f} % of one core (goal ≤ 5 %); resident {marks['rss']:.0f} → {marks['rss_end']:.0f} MB")
    print(f"heartbeat period jitter p99 {heartbeat:.2f} ms on the wire (goal ≤ 20 ms; watchdog 2 s)")
    print(f"10 Hz stamps' jitter p99 {samples:.2f} ms; the floor, a bare 10 Hz loop on the same clock: "
          f"{jitter_ms(floor, 0.1):.2f} ms → {samples / max(jitter_ms(floor, 0.1), 1e-3):.1f}× the floor")


if __name__ == "__main__":
    main()

"""Reaction time on the wire: from the sample that crosses a limit to the brake-release command
the PLC receives, at real-time pace (×1), for each path that stops the rig.

The simulator runs in processes of its own on the wall clock (plc_sim.process, ``realtime``) and
logs what a logic analyser would (plc_sim.wire_log): each thermocouple frame as it goes on the
CAN bus, each camera export as it lands, each PLC alarm bit as a scan sets it, each S7 write to
the command block as the PLC takes it. A trip: a short test (free roll 10 s) runs at ×PACE up to
braking, then at ×1 the limit is crossed (or the fault given), the service trips and releases
the brake, and the rest of the safe stop runs at ×PACE again.

  brake              the shoe steps to just under a lowered brake limit and the brake's own heat
                     carries it over (from the thermocouple frame that crosses)
  tyre               the tyre is heated past the tyre limit (from the camera export's landing)
  thermocouple-jump  a loose junction steps a reading (from the frame that completes the 1 s hold)
  overload           the axle load spikes past the rig limit (from the PLC's overload alarm bit)
  plc-alarm          the drive trips (from the PLC's drive-fault alarm bit)

The floor of each path: its sampling period (thermocouples 10 Hz, the camera folder and the PLC
as the service polls them) plus one S7 round trip measured in the same run.

    python bench/reaction.py [--trips 20] [--paths brake,tyre,…] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "bench")]

import snap7  # noqa: E402
from _timing import machine, percentile  # noqa: E402

from drivers.s7.dbmap import MEASUREMENTS  # noqa: E402
from plc_sim import analyser  # noqa: E402
from plc_sim.plc import overload_n  # noqa: E402
from rig_daq.acquisition import RigIO  # noqa: E402
from rig_daq.acquisition.devices import Camera, Plc, ThermocoupleDevice  # noqa: E402
from rig_daq.config import RigConfig  # noqa: E402
from rig_daq.protocol import AlpineTest, TestRequest  # noqa: E402
from rig_daq.protocol.phases import Phase  # noqa: E402
from rig_daq.protocol.request import MIN_PHASE_S  # noqa: E402
from rig_daq.protocol.safety import THERMOCOUPLE_FAULT_S  # noqa: E402
from rig_daq.rig.simulated import simulated_rig  # noqa: E402
from rig_daq.thermal import DEFAULT_AMBIENT_C, wheel_model  # noqa: E402

PATHS = ("brake", "tyre", "thermocouple-jump", "overload", "plc-alarm")
PACE = 60.0             # × real time before braking and after the release
CAMERA_INTERVAL_S = 4.0  # the simulated camera exports this often (the lab's is set in rig.toml)
# The brake path's limit sits above the shoe's free-roll steady state (the model's), so no free roll
# of any length, at any pace, reaches it: the shoe's reading at rest + that rise + this margin.
BRAKE_MARGIN_C = 1.0
BRAKE_STEP_BELOW_C = 0.3  # at ×1 the shoe steps to this far under the limit (6 × the noise): braking crosses it
JUMP_C = 40.0
SETTLE_S = 0.5           # at ×1 this long before the fault is given
POWER_W = 4000.0
WHEEL = "dual-steel"


@dataclass
class Trip:
    path: str
    reaction_s: float        # from the crossing (or the sample that completes the hold) to the release
    hold_s: float            # the monitor's hold, on top
    outcome: str
    reason: str


def fast_when_stopping(test: AlpineTest, sim: Any, pace: float) -> bool:
    """Once the test is stopping, the rest of the safe stop at ×``pace``; whether it is stopping."""
    if test.stopping and sim.pace.factor != pace:
        sim.pace.set(pace)
    return test.stopping


def _shoe_c(thermocouples: ThermocoupleDevice) -> float:
    """The shoe's reading now (-inf while it is not a good one)."""
    sample = thermocouples.readings.get("shoe")
    return sample.temperature_c if sample is not None and math.isfinite(sample.temperature_c) else -math.inf


def free_roll_rise_c(wheel: str, ambient_c: float = DEFAULT_AMBIENT_C) -> float:
    """How far above ambient the shoe settles in free roll (the model's steady state at no braking):
    the most a free roll of any length warms it from cold."""
    return wheel_model(wheel).steady_state(0.0, ambient_c)["temperature_c"]["shoe"] - ambient_c


def brake_limit_c(io: RigIO, wheel: str) -> float:
    """The brake path's lowered limit for a test on the rig at rest: its shoe reading (a second's
    mean, the thermocouple's offset in it) + the free roll's rise + the margin."""
    readings = []
    for _ in range(10):
        io.clock.sleep(0.1)
        shoe = io.thermocouples.read().get("shoe")
        if shoe is not None and math.isfinite(shoe.temperature_c):
            readings.append(shoe.temperature_c)
    if not readings:
        raise RuntimeError("brake: the shoe thermocouple gives no reading at rest")
    return statistics.fmean(readings) + free_roll_rise_c(wheel) + BRAKE_MARGIN_C


def trips(path: str, count: int, config: RigConfig | None = None, seed: int = 0, pace: float = PACE,
          data_dir: str | Path | None = None) -> Iterator[Trip]:
    """``count`` tests tripped on ``path`` at ×1, one after the other on one simulator (mended and
    cooled between them); each one's reaction time on the wire."""
    config = config or RigConfig()
    with tempfile.TemporaryDirectory() as scratch, \
            simulated_rig(config, speed=pace, process=True, realtime=True, seed=seed,
                          camera_interval_s=CAMERA_INTERVAL_S) as io:
        for _ in range(count):
            yield _trip(io, path, pace, data_dir or scratch)
            io.simulator.rest()
            for _ in range(20):   # the frames sent since the test ended read, and the scan loop on time
                io.clock.sleep(0.1)
                io.thermocouples.read()
            io.camera.poll()      # the exports of the hot tyre, taken after the test ended, are not the next one's


def _trip(io: RigIO, path: str, pace: float, data_dir: str | Path) -> Trip:
    """One test: at ×``pace`` up to braking, ×1 from brake-on, the fault given once the service is on
    time there; nothing of the set-up depends on how long the free roll ran or on the machine's load."""
    sim, config = io.simulator, io.config
    marks: dict[str, float] = {}
    seen: list[str] = []
    brake = brake_limit_c(io, WHEEL) if path == "brake" else None
    fire = _faults(sim, config, brake)[path]

    def hook(test: AlpineTest) -> None:
        seen[:] = [test.phase.value]
        if fast_when_stopping(test, sim, pace) or test.phase is not Phase.BRAKING or "fired" in marks:
            return
        if "x1" not in marks:
            sim.pace.set(1.0)
            marks["x1"] = time.monotonic()
        elif time.monotonic() - marks["x1"] >= SETTLE_S:   # the service on time at ×1 (a tick late at ×60)
            marks["fired"] = time.monotonic()
            fire(test.thermocouples)

    request = TestRequest(WHEEL, POWER_W, MIN_PHASE_S / 3600, 1.0, brake_limit_c=brake)
    meta = AlpineTest(io, request, data_dir, hooks=[hook]).run()
    if "fired" not in marks:
        raise RuntimeError(f"{path}: the test ended in its {seen[0] if seen else 'start'} phase, before the fault was "
                           f"given ({meta['outcome']}: {meta.get('abort_reason')})")
    since = marks["fired"]
    crossed, hold = _crossing(path, sim, config, since, brake)
    released = analyser.brake_released(sim.call("command_log", since - 5.0), since)
    if crossed is None or released is None:
        raise RuntimeError(f"{path}: no crossing or no release on the wire ({meta.get('abort_reason')})")
    return Trip(path, released - crossed, hold, meta["outcome"], meta.get("abort_reason") or "")


def _faults(sim: Any, config: RigConfig, brake_limit: float | None) -> dict[str, Callable[[ThermocoupleDevice], None]]:
    def heat_shoe(thermocouples: ThermocoupleDevice) -> None:   # a step well inside the jump check's allowance
        assert brake_limit is not None
        sim.heat_shoe(brake_limit - BRAKE_STEP_BELOW_C - _shoe_c(thermocouples))

    def heat_tyre(_: ThermocoupleDevice) -> None:
        sim.heat_tyre(config.protocol.tyre_limit_c + 5.0 - sim.snapshot()["tyre_c"])

    def overload(_: ThermocoupleDevice) -> None:
        sim.spike_load(overload_n(config.limits) - config.protocol.axle_force_n + 2000.0)

    return {"brake": heat_shoe, "tyre": heat_tyre, "overload": overload, "plc-alarm": lambda _: sim.drive_fault(),
            "thermocouple-jump": lambda _: sim.jump_thermocouple("bolt", JUMP_C)}


def _crossing(path: str, sim: Any, config: RigConfig, since: float,
              brake_limit: float | None) -> tuple[float | None, float]:
    """When the limit was crossed on the wire (the hold completed, where there is one), and the hold."""
    wire = sim.call("wire_log", since - 1.0)   # and the sample before the fault
    if path == "tyre":
        return analyser.first_export_above(wire["exports"], "tyre_avg_c", config.protocol.tyre_limit_c, since), 0.0
    if path in ("overload", "plc-alarm"):
        bit = "alarm_overload" if path == "overload" else "alarm_drive_fault"
        return analyser.alarm_at(wire["alarms"], bit, since), 0.0
    samples = analyser.frame_values(wire["frames"], config.can_thermocouples)
    if path == "brake":
        return analyser.first_above(samples, "shoe", brake_limit, since), 0.0
    jumped = analyser.first_jump(samples, "bolt", JUMP_C, since)
    if jumped is None:
        return None, THERMOCOUPLE_FAULT_S
    completes = next((mono for mono, _ in samples if mono >= jumped + THERMOCOUPLE_FAULT_S - 0.05), None)
    return completes, THERMOCOUPLE_FAULT_S


def s7_round_trip_s(samples: int = 200) -> float:
    """The p99 of one S7 read of DB12 against the simulator's server, on this machine now."""
    with simulated_rig(process=True, realtime=True) as io:
        client = snap7.Client()
        client.connect(io.config.plc.host, io.config.plc.rack, io.config.plc.slot, io.config.plc.port)
        times = []
        for _ in range(samples):
            start = time.perf_counter()
            client.db_read(MEASUREMENTS.number, 0, MEASUREMENTS.size)
            times.append(time.perf_counter() - start)
        client.disconnect()
    return percentile(times, 99)


def floors_s(round_trip_s: float) -> dict[str, float]:
    """Each path's floor: the period its sample waits for the service at most, and one round trip."""
    tc, camera, plc = (1.0 / d.rate_hz for d in (ThermocoupleDevice, Camera, Plc))
    return {"brake": tc + round_trip_s, "tyre": camera + round_trip_s, "thermocouple-jump": tc + round_trip_s,
            "overload": plc + round_trip_s, "plc-alarm": plc + round_trip_s}


def summary(trips: list[Trip], floors: dict[str, float]) -> dict[str, dict[str, float]]:
    out = {}
    for path in dict.fromkeys(t.path for t in trips):
        times = [t.reaction_s for t in trips if t.path == path]
        hold = next(t.hold_s for t in trips if t.path == path)
        ms = {"p50_ms": statistics.median(times), "p99_ms": percentile(times, 99), "max_ms": max(times),
              "floor_ms": floors[path], "hold_ms": hold}
        out[path] = {**{k: round(1e3 * v, 2) for k, v in ms.items()}, "trips": len(times)}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trips", type=int, default=20, help="trips of each path (default 20)")
    parser.add_argument("--paths", default=",".join(PATHS), help=f"comma-separated, of {', '.join(PATHS)}")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON only")
    args = parser.parse_args()
    paths = [p.strip() for p in args.paths.split(",") if p.strip()]
    unknown = sorted(set(paths) - set(PATHS))
    if unknown or args.trips < 1:
        parser.error(f"unknown path(s) {', '.join(unknown)}; choose from {', '.join(PATHS)}" if unknown
                     else "--trips must be at least 1")
    start = time.perf_counter()
    done: list[Trip] = []
    for path in paths:
        for n, t in enumerate(trips(path, args.trips)):
            done.append(t)
            if not args.json:
                print(f"\r{path:18s} trip {n + 1:2d}/{args.trips}: {1e3 * t.reaction_s:6.1f} ms "
                      f"({t.reason[:60]})", end="", flush=True, file=sys.stderr)
        if not args.json:
            print(file=sys.stderr)
    figures = summary(done, floors_s(s7_round_trip_s()))
    if args.json:
        print(json.dumps({"machine": machine(), "paths": figures}, indent=1))
        return
    print(f"reaction on the wire at ×1, {args.trips} trips per path, {machine()} "
          f"({time.perf_counter() - start:.0f} s)")
    print(f"{'path':18s} {'p50 ms':>8s} {'p99 ms':>8s} {'max ms':>8s} {'floor ms':>9s} {'hold ms':>8s}  p99/floor")
    for path, f in figures.items():
        print(f"{path:18s} {f['p50_ms']:8.1f} {f['p99_ms']:8.1f} {f['max_ms']:8.1f} {f['floor_ms']:9.1f} "
              f"{f['hold_ms']:8.0f}  {f['p99_ms'] / f['floor_ms']:.2f}")


if __name__ == "__main__":
    main()

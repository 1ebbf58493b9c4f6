"""The start-up checks: what must hold before anything moves. Each failure is an Abort whose
reason starts with "check failed:" and says what to look at."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from drivers.thermocouples import THERMOCOUPLES

from .disk import MB, free_bytes, reserve_bytes, write_rate_bytes_per_s
from .safety import Abort

if TYPE_CHECKING:
    from .alpine import AlpineTest

ALARMS = ("safe_state", "alarm_watchdog", "alarm_overload", "alarm_drive_fault")


def run_checks(test: AlpineTest) -> None:
    """PLC idle and free of alarms, thermocouples plausible, load cell answering, camera exporting,
    room on the data disk for the whole test; records the ambient and holds the disk reserve."""
    plc, p = test.io.plc, test.protocol
    m = plc.read_measurements()
    if any(m[a] for a in ALARMS):
        plc.beat()
        plc.write_commands(reset=True, drive_on=False, load_on=False, brake_loop_on=False)
        test.ticks(10)
        plc.write_commands(reset=False)
        test.ticks(10)
        m = plc.read_measurements()
        left = [a for a in ALARMS if m[a]]
        if left:
            raise Abort(f"check failed: the PLC keeps {', '.join(left)} after a reset; clear the cause at the rig "
                        "(drive, hydraulics) and acknowledge it on the PLC")
        test.folder.event(test.t, "info", "PLC alarms acknowledged before the test")
    if m["drive_running"] or m["brake_loop_active"] or m["speed_kmh"] > 0.5:
        raise Abort(f"check failed: the rig is already moving (drive {'on' if m['drive_running'] else 'off'}, "
                    f"speed {m['speed_kmh']:.1f} km/h, brake loop {'on' if m['brake_loop_active'] else 'off'})")
    test.ticks(20)                                  # thermocouples: two seconds of samples
    readings = test.latest.get("thermocouples", {})
    bad = [f"{n} {s.status.value}" for n, s in readings.items() if not s.ok]
    missing = [n for n in THERMOCOUPLES if n not in readings]
    if bad or missing:
        raise Abort(f"check failed: thermocouples not plausible ({', '.join(bad + [f'{n} missing' for n in missing])})")
    ambient = next((s.cold_junction_c for s in readings.values() if math.isfinite(s.cold_junction_c)), None)
    sample = test.io.loadcell.read()
    if not sample.ok:
        raise Abort(f"check failed: {sample.error}")
    wait = p.camera_silent_intervals * test.config.camera.interval_s + 5
    if not test.wait(lambda: "thermal" in test.latest, wait):
        raise Abort(f"check failed: no readable camera export within {wait:g} s in {test.io.camera.directory}")
    _check_disk(test)
    test.folder.save(ambient_c=ambient)
    test.folder.event(test.t, "info", f"checks passed: PLC, thermocouples, load cell {sample.force_n:.0f} N, "
                                      f"camera, ambient {ambient} °C")


def _check_disk(test: AlpineTest) -> None:
    """Room for the whole test at the rates of these first seconds, and the reserve held back."""
    folder, r = test.folder, test.request
    image = folder.path / test.latest["thermal_file"]
    rate = write_rate_bytes_per_s(folder, max(test.t, 1.0), image, test.config.camera.interval_s)
    reserve = reserve_bytes(folder, rate, test.safe_stop_max_s)
    needed = rate * (r.free_roll_h + r.braking_h) * 3600 + 2 * reserve
    free = free_bytes(folder.path)
    if free < needed:
        raise Abort(f"check failed: the data disk at {folder.path.parent} has {free / MB:.1f} MB free; this test "
                    f"writes about {needed / MB:.1f} MB ({rate / 1e3:.1f} kB/s for "
                    f"{r.free_roll_h + r.braking_h:g} h, and a reserve for the safe stop)")
    folder.reserve(reserve)
    test.arm_disk(round(reserve / MB, 2))
    folder.event(test.t, "info", f"data disk: {free / MB:.1f} MB free, the test writes about {needed / MB:.1f} MB; "
                                 f"{reserve / MB:.2f} MB held back for the final records")

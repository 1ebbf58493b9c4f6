"""The start-up checks: what must hold before anything moves. Each failure is an Abort whose
reason starts with "check failed:" and says what to look at.

They see the rig through the acquisition loop (which samples and records while they wait) and
the drivers; what they find (the ambient, the disk reserve) they hand back to the sequence.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from drivers.thermocouples import THERMOCOUPLES
from rig_daq.acquisition import Acquisition, RigIO
from rig_daq.config import ProtocolConfig

from .cold_start import cold_start
from .disk import MB, free_bytes, reserve_bytes, write_rate_bytes_per_s
from .safety import Abort

ALARMS = ("safe_state", "alarm_watchdog", "alarm_overload", "alarm_drive_fault")


class Checked(NamedTuple):
    reserve_mb: float           # held back for a safe stop's records (the disk monitor's floor)
    warm_start: dict | None     # a warm start the request allowed (run.json's warm_start), else None


def start_up_checks(loop: Acquisition, io: RigIO, p: ProtocolConfig, planned_s: float, safe_stop_s: float,
                    wheel: str, allow_warm_start: str | None = None) -> Checked:
    """PLC idle and free of alarms, thermocouples plausible (the ambient, their cold junction, into
    run.json), load cell answering, camera exporting, the wheel cold (rig_daq.protocol.cold_start),
    room on the data disk for the ``planned_s`` of the test; holds the disk reserve."""
    plc, folder = io.plc, loop.folder
    m = plc.read_measurements()
    if any(m[a] for a in ALARMS):
        plc.beat()
        plc.write_commands(reset=True, drive_on=False, load_on=False, brake_loop_on=False)
        loop.ticks(loop.ticks_per_s)
        plc.write_commands(reset=False)
        loop.ticks(loop.ticks_per_s)
        m = plc.read_measurements()
        left = [a for a in ALARMS if m[a]]
        if left:
            raise Abort(f"check failed: the PLC keeps {', '.join(left)} after a reset; clear the cause at the rig "
                        "(drive, hydraulics) and acknowledge it on the PLC")
        folder.event(loop.t, "info", "PLC alarms acknowledged before the test")
    if m["drive_running"] or m["brake_loop_active"] or m["speed_kmh"] > p.stopped_speed_kmh:
        raise Abort(f"check failed: the rig is already moving (drive {'on' if m['drive_running'] else 'off'}, "
                    f"speed {m['speed_kmh']:.1f} km/h, brake loop {'on' if m['brake_loop_active'] else 'off'})")
    loop.ticks(max(1, round(p.checks_thermocouple_s * loop.ticks_per_s)))   # thermocouples: a few seconds
    readings = loop.device("thermocouples.csv").readings
    bad = [f"{n} {s.status.value}" for n, s in readings.items() if not s.ok]
    missing = [n for n in THERMOCOUPLES if n not in readings]
    if bad or missing:
        raise Abort(f"check failed: thermocouples not plausible ({', '.join(bad + [f'{n} missing' for n in missing])})")
    ambient = next((s.cold_junction_c for s in readings.values() if math.isfinite(s.cold_junction_c)), None)
    folder.save(ambient_c=ambient)   # in run.json from here, a start refused below included
    sample = io.loadcell.read()
    if not sample.ok:
        raise Abort(f"check failed: {sample.error}")
    camera = loop.device("thermal.csv")
    interval = io.config.camera.interval_s
    wait = p.camera_silent_intervals * interval + p.checks_camera_margin_s
    if not loop.wait(lambda: camera.latest is not None, wait):
        raise Abort(f"check failed: no readable camera export within {wait:g} s in {io.camera.directory}")
    warm = cold_start(wheel, readings, camera.latest, ambient, p.start_within_c, allow_warm_start)
    if warm is not None:
        folder.event(loop.t, "operator", f"warm start allowed: the {warm['channel']} is "
                                         f"{warm['above_ambient_c']:.1f} °C above ambient (more than "
                                         f"{p.start_within_c:g} °C); reason: {warm['reason']}")
    reserve_mb = _check_disk(loop, camera.latest["file"], interval, planned_s, safe_stop_s)
    folder.event(loop.t, "info", f"checks passed: PLC, thermocouples, load cell {sample.force_n:.0f} N, "
                                 f"camera, ambient {ambient} °C, {'a warm' if warm else 'a cold'} wheel")
    return Checked(reserve_mb, warm)


def _check_disk(loop: Acquisition, image_file: str, interval_s: float, planned_s: float, safe_stop_s: float) -> float:
    """Room for the whole test at the rates of these first seconds, and the reserve held back (MB)."""
    folder = loop.folder
    image = folder.path / image_file
    rate = write_rate_bytes_per_s(folder, max(loop.t, 1.0), image, interval_s)
    reserve = reserve_bytes(folder, rate, safe_stop_s)
    needed = rate * planned_s + 2 * reserve
    free = free_bytes(folder.path)
    hours = planned_s / 3600
    if free < needed:
        raise Abort(f"check failed: the data disk at {folder.path.parent} has {free / MB:.1f} MB free; this test "
                    f"writes about {needed / MB:.1f} MB ({rate / 1e3:.1f} kB/s for {hours:g} h, and a reserve for "
                    "the safe stop)")
    folder.reserve(reserve)
    folder.event(loop.t, "info", f"data disk: {free / MB:.1f} MB free, the test writes about {needed / MB:.1f} MB; "
                                 f"{reserve / MB:.2f} MB held back for the final records")
    return round(reserve / MB, 2)

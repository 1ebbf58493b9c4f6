"""The safety table: every monitor that can stop a test, what it reads, and the phases it is armed in.

The protocol feeds each group's readings as they arrive (`Safety.check(group, t, readings)`);
the first monitor that trips raises `Abort` with its reason. Nothing is armed while stopping.
The start-up checks and the sequence's own time-outs (load or speed not reached) are in
`checks.py` and `alpine.py`; README's safety section lists all of them.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from drivers.thermocouples import THERMOCOUPLES
from rig_daq.config import ProtocolConfig
from rig_daq.schema import Limits

from .monitors import Above, Alarm, Condition, Deviation, Frozen, Monitor, Silent
from .phases import Phase

C, L, S, F, B = Phase.CHECKS, Phase.LOADING, Phase.SPIN_UP, Phase.FREE_ROLL, Phase.BRAKING
ALWAYS = frozenset({C, L, S, F, B})
MOVING = frozenset({L, S, F, B})          # from loading on: the checks phase has checks of its own
THERMOCOUPLE_FAULT_S = 1.0                # a channel must be bad this long (not one glitch)


class Abort(Exception):
    def __init__(self, reason: str, kind: str = "fault") -> None:
        super().__init__(reason)
        self.reason, self.kind = reason, kind


@dataclass(frozen=True)
class Armed:
    group: str            # which samples feed it: thermocouples, plc, camera, loadcell, disk
    reading: str          # the key of the reading in that group's samples
    monitor: Monitor
    phases: frozenset[Phase]


def safety_table(p: ProtocolConfig, limits: Limits, camera_interval_s: float,
                 disk_reserve_mb: float = 0.0) -> tuple[Armed, ...]:
    """The one table (README: "Safety"). Order matters only when two trip on the same sample."""
    camera_s = p.camera_silent_intervals * camera_interval_s
    load_band_n = p.load_fault_pct / 100 * p.axle_force_n
    watchdog = "its heartbeat watchdog releases the brake and drops the load"
    tcs = tuple(Armed("thermocouples", n, Condition(f"thermocouple {n}", THERMOCOUPLE_FAULT_S,
                                                    f"{n}: open, out of range, stale, frozen or a jump"), MOVING)
                for n in THERMOCOUPLES)
    return (
        #     group           reading          monitor                                                 armed in
        Armed("thermocouples", "shoe_c", Above("brake temperature", limits.brake_c, "°C"), ALWAYS),
        *tcs,
        Armed("camera", "tyre_avg_c", Above("average tyre temperature", limits.tyre_c, "°C"), ALWAYS),
        Armed("camera", "readable_t", Silent("camera", camera_s, f"no readable export, more than "
                                             f"{p.camera_silent_intervals:g} intervals of {camera_interval_s:g} s, "
                                             "while braking"), frozenset({B})),
        Armed("plc", "answered_t", Silent("PLC", p.plc_lost_abort_s, f"no answer over S7; {watchdog}",
                                          word="unreachable"), ALWAYS),
        Armed("plc", "scan_count", Frozen("PLC scan counter", p.plc_frozen_s,
                                          meaning="the PLC program is not running (CPU in STOP?)"), ALWAYS),
        Armed("plc", "alarm_watchdog", Alarm("PLC heartbeat watchdog", "the PLC lost the service's heartbeat and "
                                                                         "went to its safe state"), MOVING),
        Armed("plc", "alarm_overload", Alarm("axle overload", "the PLC measured an axle force beyond the rig limit "
                                                              "and went to its safe state"), MOVING),
        Armed("plc", "safe_state", Alarm("PLC safe state", "the PLC released the brake and dropped the load on its "
                                                           "own (emergency stop or an interlock)"), MOVING),
        Armed("plc", "alarm_drive_fault", Alarm("drive fault", "the drive reports a fault (SINAMICS alarm bit) and "
                                                               "coasts to a stop"), MOVING),
        Armed("plc", "axle_force_n", Deviation("axle load", p.axle_force_n, load_band_n, "N", p.load_fault_s),
              frozenset({F, B})),
        Armed("plc", "alarm_ppr_saturated", Alarm("braking pressure", "the pressure regulator is at its limit: the "
                                                                      "braking power cannot be held",
                                                  p.ppr_saturated_abort_s), frozenset({B})),
        Armed("loadcell", "answered_t", Silent("load cell", p.loadcell_silent_s, "no answer from the WP231 over "
                                                                                  "Modbus"), MOVING),
        Armed("disk", "write_error", Condition("data disk", rule="a write to the run folder fails"), ALWAYS),
        Armed("disk", "free_mb", Above("data disk free space", disk_reserve_mb, "MB", kind="fault", below=True,
                                       what="the final records need",
                                       rule="free space < a safe stop's records (measured at the checks)"),
              ALWAYS),
    )


class WiringError(ValueError):
    """A monitor of the table that no device feeds: it would never trip."""


class Safety:
    """Arms the table's monitors by phase and checks the samples fed to it. ``provided``: each group's
    readings as the devices give them (`acquisition.devices.provided`); a row whose group or reading
    is not there is a WiringError now, not a monitor that silently never trips."""

    def __init__(self, table: Iterable[Armed], provided: Mapping[str, Iterable[str]]) -> None:
        self.table = tuple(table)
        for row in self.table:
            if row.group not in provided:
                raise WiringError(f"safety table: {row.monitor.name!r} is fed by group {row.group!r}, which no "
                                  f"device provides (groups: {', '.join(provided)})")
            if row.reading not in set(provided[row.group]):
                raise WiringError(f"safety table: {row.monitor.name!r} reads {row.group}.{row.reading}, which the "
                                  f"{row.group} device does not provide ({', '.join(provided[row.group])})")
        self._armed: dict[str, list[tuple[str, Monitor]]] = {}
        self.phase: Phase | None = None

    def enter(self, phase: Phase) -> None:
        """Arm what the table arms in ``phase``; a monitor armed anew starts from rest."""
        armed: dict[str, list[tuple[str, Monitor]]] = {}
        for row in self.table:
            if phase in row.phases:
                if self.phase not in row.phases:
                    row.monitor.reset()
                armed.setdefault(row.group, []).append((row.reading, row.monitor))
        self._armed, self.phase = armed, phase

    def check(self, group: str, t: float, readings: Mapping[str, Any]) -> None:
        """Feed one sample of ``group``; raises Abort with the reason of the first monitor that trips."""
        for reading, monitor in self._armed.get(group, ()):
            if reading in readings:
                trip = monitor.update(t, readings[reading])
                if trip is not None:
                    raise Abort(trip.reason, trip.kind)

    def monitor(self, group: str, reading: str) -> Monitor:
        """The monitor fed by ``group``.``reading`` (its wiring, not its display name); KeyError if none."""
        for row in self.table:
            if (row.group, row.reading) == (group, reading):
                return row.monitor
        raise KeyError(f"the safety table has no monitor on {group}.{reading}")

    def armed(self) -> list[str]:
        return [m.describe() for rows in self._armed.values() for _, m in rows]


def table_markdown(table: Iterable[Armed]) -> str:
    """The table as README shows it: a row per monitor, a column per phase."""
    phases = (C, L, S, F, B)
    lines = ["| monitor | trips when | fed by | " + " | ".join(p.value for p in phases) + " |",
             "|---|---|---|" + "---|" * len(phases)]
    for row in table:
        marks = " | ".join("●" if p in row.phases else "" for p in phases)
        lines.append(f"| {row.monitor.name} | {row.monitor.describe()} | {row.group}.{row.reading} | {marks} |")
    return "\n".join(lines)

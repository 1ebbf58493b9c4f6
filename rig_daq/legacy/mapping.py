"""legacy.toml: how the old rig's files name their columns, and what clock they kept.

The PLC GUI was the lab's own program, so its columns and time format are the site's; the
defaults are the ones its CSV header had on the rig of spec §1. Every key is optional.
"""

from __future__ import annotations

import zoneinfo
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from drivers.config import CameraConfig, ConfigError, build_document, load_toml

PLC_QUANTITIES = ("speed_kmh", "driving_power_w", "axle_force_n", "motor_torque_nm", "braking_pressure_bar")


@dataclass(frozen=True)
class PlcLogMap:
    """The PLC GUI's 1 Hz CSV: its time column and format, and which column holds which quantity."""

    time_column: str = "Time"
    time_format: str = "%d/%m/%Y %H:%M:%S"
    delimiter: str = ""          # "" : found from the header line (comma, semicolon or tab)
    decimal: str = "."
    columns: dict[str, str] = field(default_factory=lambda: {
        "speed_kmh": "Speed", "driving_power_w": "Power", "axle_force_n": "Force",
        "motor_torque_nm": "Torque", "braking_pressure_bar": "Pressure"})


@dataclass(frozen=True)
class ThermocoupleMap:
    """LabVIEW's channel names for the junctions; time column and format of a plain CSV log."""

    channels: dict[str, str] = field(default_factory=lambda: {
        "beam": "Temperature_0", "shoe": "Temperature_1", "bolt": "Temperature_2"})
    time_column: str = "Time"
    time_format: str = "%Y-%m-%d %H:%M:%S.%f"
    delimiter: str = ""
    decimal: str = "."


@dataclass(frozen=True)
class ClockMap:
    """The zone the old PCs' clocks showed: times without one (PLC GUI, LVM Date/Time, EXIF) are read in it."""

    timezone: str = "UTC"


@dataclass(frozen=True)
class LegacyMap:
    plc: PlcLogMap = PlcLogMap()
    thermocouples: ThermocoupleMap = ThermocoupleMap()
    camera: CameraConfig = CameraConfig()
    clock: ClockMap = ClockMap()

    @property
    def zone(self) -> zoneinfo.ZoneInfo:
        return zoneinfo.ZoneInfo(self.clock.timezone)


def parse_map(raw: dict[str, Any]) -> LegacyMap:
    legacy = build_document(LegacyMap, raw)
    unknown_q = set(legacy.plc.columns) - set(PLC_QUANTITIES)
    if unknown_q:
        raise ConfigError(f"[plc].columns: unknown quantity {', '.join(sorted(unknown_q))}; "
                          f"valid: {', '.join(PLC_QUANTITIES)}")
    if "driving_power_w" not in legacy.plc.columns or "speed_kmh" not in legacy.plc.columns:
        raise ConfigError("[plc].columns must name the speed_kmh and driving_power_w columns (phases and "
                          "braking power come from them)")
    if "shoe" not in legacy.thermocouples.channels:
        raise ConfigError("[thermocouples].channels must name the shoe channel (the brake-on time comes from it)")
    try:
        zoneinfo.ZoneInfo(legacy.clock.timezone)
    except (zoneinfo.ZoneInfoNotFoundError, ValueError):
        raise ConfigError(f"[clock].timezone {legacy.clock.timezone!r} is not a known time zone "
                          "(e.g. \"Africa/Johannesburg\", \"UTC\")") from None
    return legacy


def load_map(path: str | Path | None) -> LegacyMap:
    """legacy.toml, or the defaults when ``path`` is None; a bad key is a ConfigError naming it."""
    return LegacyMap() if path is None else load_toml(path, "column map", parse_map)

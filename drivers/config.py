"""The wires' sections of rig.toml: addresses, register maps, camera geometry, rig limits.

Sites differ, so everything a site may change lives in rig.toml rather than in code. Each driver's
section is a dataclass here with defaults that match the built-in simulator, and every setting
carries what it allows (`setting`: a range, a choice; drivers.settings builds a section and refuses
anything else, naming `[section].key`, the value and what is allowed). The application owns the whole file
(`rig_daq.config`: the protocol's and the service's sections, and the loader).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from .settings import Bounds, ConfigError, build_document, build_section, check_value, load_toml, positive, setting

__all__ = ["Bounds", "ConfigError", "SetpointRanges", "WireConfig", "build_document", "build_section",
           "check_value", "load_toml", "positive", "setting"]


@dataclass(frozen=True)
class SetpointRanges:
    """What the rig may be asked for (rig.toml's [limits]): checked before any setpoint is written."""

    speed_kmh: Bounds = Bounds(0.0, 25.0, "km/h")          # chain drive
    driving_power_w: Bounds = Bounds(0.0, 30000.0, "W")    # 30 kW SINAMICS G120 motor
    axle_force_n: Bounds = Bounds(0.0, 25000.0, "N")       # hydraulic cylinder and frame

    def check(self, where: str) -> None:
        """The rated values are hard bounds: a range may be narrowed in rig.toml, never widened past them."""
        rated = SetpointRanges()
        for name in ("speed_kmh", "driving_power_w", "axle_force_n"):
            given, most = getattr(self, name), getattr(rated, name)
            if given.low < most.low or given.high > most.high:
                raise ConfigError(f"[{where}].{name} = [{given.low:g}, {given.high:g}] {most.unit}: must lie within "
                                  f"the rig's rated [{most.low:g}, {most.high:g}] {most.unit} (narrow it, never widen)")


@dataclass(frozen=True)
class PlcConfig:
    """The S7-1200 (CPU 1212C): PUT/GET enabled, non-optimised DBs (see drivers/s7/dbmap.py)."""

    host: str = "127.0.0.1"
    port: int = setting(102, 1, 65535)
    rack: int = setting(0, 0, 7)
    slot: int = setting(1, 0, 31)
    connect_timeout_s: float = positive(2.0, "s", 60.0)
    read_timeout_s: float = positive(1.0, "s", 1.5)        # well under the PLC's heartbeat watchdog (spec §2: 2 s)
    reconnect_attempts: int = setting(3, 0, 100)
    reconnect_delay_s: float = positive(0.5, "s", 60.0)
    reconnect_backoff: float = setting(2.0, 1.0, 10.0)


LOADCELL_REGISTER_TYPES = ("holding", "input")
LOADCELL_DATA_TYPES = ("float32", "int32", "uint32", "int16", "uint16")   # pymodbus DATATYPE names, lower case
LOADCELL_WORD_ORDERS = ("big", "little")


@dataclass(frozen=True)
class LoadCellConfig:
    """SIWAREX WP231 process value over Modbus TCP; the register map is the site's."""

    host: str = "127.0.0.1"
    port: int = setting(502, 1, 65535)
    device_id: int = setting(1, 0, 247)                 # Modbus unit identifiers
    register: int = setting(100, 0, 65535)
    register_type: str = setting("holding", choices=LOADCELL_REGISTER_TYPES)
    data_type: str = setting("float32", choices=LOADCELL_DATA_TYPES)
    word_order: str = setting("big", choices=LOADCELL_WORD_ORDERS)
    scale: float = setting(9.80665, 0.0, unit="N per register unit", low_open=True)   # the WP231 reports kg
    timeout_s: float = positive(1.0, "s", 10.0)


THERMOCOUPLE_NAMES = ("beam", "shoe", "bolt")   # the rig's junctions (rig_daq.schema names their columns)
CANMOD_CONNECTORS = ("TL", "TR", "BL", "BR")    # the CANmod.temp's connectors: top-left … bottom-right
CAN_EXTENDED_ID_MAX = 0x1FFFFFFF


def check_channels(key: str, channels: dict[str, Any], allowed: tuple[str, ...] | None) -> None:
    """Each thermocouple on a channel of its own (``allowed``: the only channel names). Names beyond the
    rig's junctions are allowed: a spare channel wired for commissioning (`rig-daq check` reports it)."""
    for name, channel in channels.items():
        if not isinstance(channel, str) or not channel or (allowed is not None and channel not in allowed):
            words = f"one of {', '.join(allowed)}" if allowed is not None else "a channel name"
            raise ConfigError(f"{key}.{name} = {channel!r}: must be {words}")
    if len(set(channels.values())) != len(channels):
        raise ConfigError(f"{key}: two thermocouples on one channel ({channels})")


@dataclass(frozen=True)
class CanThermocoupleConfig:
    """CSS Electronics CANmod.temp on a CAN bus: which connector (TL, TR, BL, BR) is which thermocouple,
    the frame IDs set on the module (message name → ID; empty: the DBC's), and the DBC (None: shipped)."""

    interface: str = "socketcan"
    channel: str = "can0"
    bitrate: int = setting(500000, 10000, 1000000, "bit/s")
    channels: dict[str, str] = field(default_factory=lambda: {"beam": "TL", "shoe": "TR", "bolt": "BL"})
    frame_ids: dict[str, int] = field(default_factory=dict)
    dbc: str | None = None
    frame_timeout_s: float = positive(1.0, "s", 10.0)
    options: dict[str, Any] = field(default_factory=dict)   # extra python-can Bus arguments (host, port…)

    def check(self, where: str) -> None:
        check_channels(f"[{where}].channels", self.channels, CANMOD_CONNECTORS)
        for name, frame_id in self.frame_ids.items():
            if isinstance(frame_id, bool) or not isinstance(frame_id, int) or not 0 <= frame_id <= CAN_EXTENDED_ID_MAX:
                raise ConfigError(f"[{where}].frame_ids.{name} = {frame_id!r}: must be a CAN identifier, 0 to "
                                  f"0x7FF (11 bits) or to 0x{CAN_EXTENDED_ID_MAX:X} (29 bits)")


@dataclass(frozen=True)
class NiThermocoupleConfig:
    """SCXI-1102 + SCXI-1303 through NI-DAQmx (optional extra `ni`)."""

    channels: dict[str, str] = field(default_factory=lambda: {
        "beam": "SC1Mod1/ai0", "shoe": "SC1Mod1/ai1", "bolt": "SC1Mod1/ai2"})
    cold_junction_channel: str = "SC1Mod1/_cjTemp"   # the SCXI-1303's sensor, read as a channel of its own

    def check(self, where: str) -> None:
        check_channels(f"[{where}].channels", self.channels, None)


@dataclass(frozen=True)
class CameraConfig:
    """FLIR T640 exports: where they land and the L1 / A1 / A2 geometry in pixels (x, y)."""

    export_dir: str = "camera"
    pattern: str = "*.jpg"
    interval_s: float = positive(30.0, "s", 3600.0)
    emissivity: float | None = setting(None, 0.0, 1.0, low_open=True)   # None: as stored in each file
    reflected_c: float | None = setting(None, -50.0, 500.0, "°C")
    line_l1: tuple[tuple[int, int], tuple[int, int]] = ((320, 300), (320, 460))   # bead → tread
    region_a1: tuple[int, int, int, int] = (280, 300, 80, 24)   # x, y, width, height: band near the bead
    region_a2: tuple[int, int, int, int] = (280, 262, 80, 24)   # outer rim edge


@dataclass(frozen=True)
class WireConfig:
    """The rig's wires and what they may be asked for: what a driver or the simulator needs of rig.toml."""

    plc: PlcConfig = PlcConfig()
    limits: SetpointRanges = SetpointRanges()
    loadcell: LoadCellConfig = LoadCellConfig()
    can_thermocouples: CanThermocoupleConfig = CanThermocoupleConfig()
    ni_thermocouples: NiThermocoupleConfig = NiThermocoupleConfig()
    camera: CameraConfig = CameraConfig()

    def wires(self) -> WireConfig:
        """The wire sections alone (a RigConfig's, for the simulator's processes)."""
        return WireConfig(**{f.name: getattr(self, f.name) for f in dataclasses.fields(WireConfig)})



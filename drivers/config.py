"""The rig configuration (rig.toml): addresses, register maps, camera geometry, rig limits.

Sites differ, so everything a site may change lives here rather than in code. Every section
has defaults that match the built-in simulator; `load_config` reports the offending key.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """A rig configuration that cannot be used, naming the key."""


@dataclass(frozen=True)
class Range:
    """An allowed closed interval of a quantity, with its unit."""

    low: float
    high: float
    unit: str

    def check(self, name: str, value: float) -> float:
        if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
            raise ValueError(f"{name} must be a finite number of {self.unit}, got {value!r}")
        if not self.low <= value <= self.high:
            raise ValueError(f"{name} {value:g} {self.unit} is outside the rig limits "
                             f"[{self.low:g}, {self.high:g}] {self.unit}")
        return float(value)


@dataclass(frozen=True)
class RigLimits:
    """What the rig may be asked for: checked before any setpoint is written."""

    speed_kmh: Range = Range(0.0, 25.0, "km/h")          # chain drive
    driving_power_w: Range = Range(0.0, 30000.0, "W")    # 30 kW SINAMICS G120 motor
    axle_force_n: Range = Range(0.0, 25000.0, "N")       # hydraulic cylinder and frame


@dataclass(frozen=True)
class PlcConfig:
    """The S7-1200 (CPU 1212C): PUT/GET enabled, non-optimised DBs (see drivers/s7/dbmap.py)."""

    host: str = "127.0.0.1"
    port: int = 102
    rack: int = 0
    slot: int = 1
    connect_timeout_s: float = 2.0
    read_timeout_s: float = 1.0
    reconnect_attempts: int = 3
    reconnect_delay_s: float = 0.5
    reconnect_backoff: float = 2.0


@dataclass(frozen=True)
class LoadCellConfig:
    """SIWAREX WP231 process value over Modbus TCP; the register map is the site's."""

    host: str = "127.0.0.1"
    port: int = 502
    device_id: int = 1
    register: int = 100
    register_type: str = "holding"      # holding | input
    data_type: str = "float32"          # float32 | int32 | uint32 | int16 | uint16
    word_order: str = "big"             # big | little
    scale: float = 9.80665              # N per register unit (the WP231 reports kg)
    timeout_s: float = 1.0


@dataclass(frozen=True)
class CanThermocoupleConfig:
    """CSS Electronics CANmod.temp on a CAN bus: which connector (TL, TR, BL, BR) is which thermocouple,
    the frame IDs set on the module (message name → ID; empty: the DBC's), and the DBC (None: shipped)."""

    interface: str = "socketcan"
    channel: str = "can0"
    bitrate: int = 500000
    channels: dict[str, str] = field(default_factory=lambda: {"beam": "TL", "shoe": "TR", "bolt": "BL"})
    frame_ids: dict[str, int] = field(default_factory=dict)
    dbc: str | None = None
    frame_timeout_s: float = 1.0
    options: dict[str, Any] = field(default_factory=dict)   # extra python-can Bus arguments (host, port…)


@dataclass(frozen=True)
class NiThermocoupleConfig:
    """SCXI-1102 + SCXI-1303 through NI-DAQmx (optional extra `ni`)."""

    channels: dict[str, str] = field(default_factory=lambda: {
        "beam": "SC1Mod1/ai0", "shoe": "SC1Mod1/ai1", "bolt": "SC1Mod1/ai2"})
    cold_junction_channel: str = "SC1Mod1/_cjTemp"
    rate_hz: float = 10.0


@dataclass(frozen=True)
class CameraConfig:
    """FLIR T640 exports: where they land and the L1 / A1 / A2 geometry in pixels (x, y)."""

    export_dir: str = "camera"
    pattern: str = "*.jpg"
    interval_s: float = 30.0
    emissivity: float | None = None          # None: as stored in each file
    reflected_c: float | None = None
    line_l1: tuple[tuple[int, int], tuple[int, int]] = ((320, 300), (320, 460))   # bead → tread
    region_a1: tuple[int, int, int, int] = (280, 300, 80, 24)   # x, y, width, height: band near the bead
    region_a2: tuple[int, int, int, int] = (280, 262, 80, 24)   # outer rim edge


@dataclass(frozen=True)
class ProtocolConfig:
    """The alpine-braking protocol (SPEC 2), its abort limits and tolerances (the safety table's)."""

    brake_limit_c: float = 300.0             # SPEC 2: stop above this brake (shoe) temperature
    tyre_limit_c: float = 80.0               # SPEC 2: stop above this average tyre temperature
    speed_kmh: float = 20.0
    axle_force_n: float = 20000.0
    free_roll_h: float = 4.0
    braking_h: float = 4.0
    max_braking_power_w: float = 4000.0      # SPEC 2: limited to 4 kW for safety
    load_tolerance_pct: float = 2.0          # to reach before going on
    load_fault_pct: float = 5.0              # sustained deviation that aborts
    load_fault_s: float = 10.0
    speed_tolerance_kmh: float = 0.5
    settle_s: float = 5.0                    # a target must hold this long to count as reached
    reach_timeout_s: float = 180.0
    free_roll_average_min: float = 10.0      # free-roll power = mean of this last stretch
    plc_lost_abort_s: float = 5.0
    plc_frozen_s: float = 3.0                # DB12's scan counter unchanged this long: the PLC is not running
    loadcell_silent_s: float = 10.0
    camera_silent_intervals: float = 2.0
    ppr_saturated_abort_s: float = 30.0
    thermocouple_source: str = "can"         # can | ni


@dataclass(frozen=True)
class ServiceConfig:
    """`rig-daq serve`: where runs go and how clients prove who they are."""

    data_dir: str = "runs"
    host: str = "127.0.0.1"
    port: int = 8000
    token: str | None = None                 # RIG_DAQ_TOKEN in the environment wins


@dataclass(frozen=True)
class RigConfig:
    plc: PlcConfig = PlcConfig()
    limits: RigLimits = RigLimits()
    loadcell: LoadCellConfig = LoadCellConfig()
    can_thermocouples: CanThermocoupleConfig = CanThermocoupleConfig()
    ni_thermocouples: NiThermocoupleConfig = NiThermocoupleConfig()
    camera: CameraConfig = CameraConfig()
    protocol: ProtocolConfig = ProtocolConfig()
    service: ServiceConfig = ServiceConfig()




def build_section(cls: type, raw: dict[str, Any], where: str) -> Any:
    """An instance of the dataclass ``cls`` from a TOML table; ConfigError names a bad key as [where].key."""
    if not isinstance(raw, dict):
        raise ConfigError(f"[{where}] must be a table")
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = set(raw) - set(known)
    if unknown:
        raise ConfigError(f"unknown key(s) {', '.join(sorted(unknown))} in [{where}]; "
                          f"valid: {', '.join(known)}")
    values: dict[str, Any] = {}
    default = cls()
    for name, value in raw.items():
        current = getattr(default, name)
        key = f"{where}.{name}"
        if isinstance(current, Range):
            if not (isinstance(value, list) and len(value) == 2 and all(isinstance(v, int | float) for v in value)
                    and value[0] <= value[1]):
                raise ConfigError(f"{key} must be [low, high] in {current.unit}, got {value!r}")
            values[name] = Range(float(value[0]), float(value[1]), current.unit)
        elif isinstance(current, tuple):
            values[name] = _tuple_like(current, value, key)
        elif current is None:  # optional values: numbers (camera overrides) or text (token)
            hint = dataclasses.fields(cls)[[f.name for f in dataclasses.fields(cls)].index(name)].type
            if "str" in str(hint):
                if not isinstance(value, str):
                    raise ConfigError(f"{key} must be a str, got {value!r}")
                values[name] = value
                continue
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"{key} must be a number, got {value!r}")
            values[name] = float(value)
        elif isinstance(current, bool | str | dict):
            if not isinstance(value, type(current)):
                raise ConfigError(f"{key} must be a {type(current).__name__}, got {value!r}")
            values[name] = value
        elif isinstance(current, int | float):
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"{key} must be a number, got {value!r}")
            values[name] = type(current)(value)
        else:
            values[name] = value
    return dataclasses.replace(default, **values)


def _tuple_like(template: tuple, value: Any, key: str) -> tuple:
    def shape(t: Any) -> Any:
        return [shape(x) for x in t] if isinstance(t, tuple) else "int"

    def convert(t: Any, v: Any) -> Any:
        if isinstance(t, tuple):
            if not isinstance(v, list) or len(v) != len(t):
                raise ConfigError(f"{key} must look like {shape(template)}, got {value!r}")
            return tuple(convert(a, b) for a, b in zip(t, v, strict=True))
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise ConfigError(f"{key} must hold non-negative pixel integers, got {value!r}")
        return v

    return convert(template, value)


def build_document(cls: type[T], raw: dict[str, Any]) -> T:
    """A dataclass of sections (each a dataclass) from a parsed TOML document; unknown sections refused."""
    defaults = cls()
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = set(raw) - set(names)
    if unknown:
        raise ConfigError(f"unknown section(s) {', '.join(sorted(unknown))}; valid: {', '.join(names)}")
    sections = {name: build_section(type(getattr(defaults, name)), raw[name], name) for name in raw}
    return dataclasses.replace(defaults, **sections)


def parse_config(raw: dict[str, Any]) -> RigConfig:
    """A RigConfig from a parsed TOML document."""
    return build_document(RigConfig, raw)


def load_toml(path: str | Path, what: str, parse: Callable[[dict[str, Any]], T]) -> T:
    """``parse`` of a TOML file; a missing file, bad TOML or a bad key is a ConfigError naming the file."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{what} {path} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{what} {path} is not valid TOML: {exc}") from None
    try:
        return parse(raw)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def load_config(path: str | Path) -> RigConfig:
    """Read rig.toml; a missing file or a bad key is a ConfigError naming it."""
    return load_toml(path, "config file", parse_config)

"""The wires' sections of rig.toml: addresses, register maps, camera geometry, rig limits.

Sites differ, so everything a site may change lives in rig.toml rather than in code. Each driver's
section is a dataclass here with defaults that match the built-in simulator, and every setting
carries what it allows (`setting`: a range, a choice); `build_section` refuses anything else,
naming `[section].key`, the value and what is allowed. The application owns the whole file
(`rig_daq.config`: the protocol's and the service's sections, and the loader).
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
class Allowed:
    """What a setting may be: a range (each end closed or open, None for none) or a set of choices."""

    low: float | None = None
    high: float | None = None
    unit: str = ""
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] = ()

    def words(self) -> str:
        if self.choices:
            return "one of " + ", ".join(self.choices)
        unit = f" {self.unit}" if self.unit else ""
        if self.high is None:
            return f"{'>' if self.low_open else '>='} {self.low:g}{unit}"
        if self.low is None:
            return f"{'<' if self.high_open else '<='} {self.high:g}{unit}"
        return f"{'(' if self.low_open else '['}{self.low:g}, {self.high:g}{')' if self.high_open else ']'}{unit}"

    def admits(self, value: Any) -> bool:
        if self.choices:
            return value in self.choices
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            return False
        return not (self.high is not None and (value >= self.high if self.high_open else value > self.high))


def setting(default: Any, low: float | None = None, high: float | None = None, unit: str = "", *,
            low_open: bool = False, high_open: bool = False, choices: tuple[str, ...] = ()) -> Any:
    """A dataclass field with what it allows (`build_section` checks it)."""
    return field(default=default, metadata={"allowed": Allowed(low, high, unit, low_open, high_open, choices)})


def positive(default: float, unit: str, high: float | None = None) -> Any:
    """A setting that must be > 0 (an interval, a hold time, a rate), and at most ``high``."""
    return setting(default, 0.0, high, unit, low_open=True)


def check_value(key: str, value: Any, rule: Allowed | None) -> None:
    """ConfigError naming ``key`` (as [section].key), the value and what is allowed."""
    if rule is None or value is None or rule.admits(value):
        return
    shown = f"{value:g} {rule.unit}".rstrip() if isinstance(value, int | float) else repr(value)
    raise ConfigError(f"{key} = {shown}: must be {rule.words()}")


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

    def check(self, where: str) -> None:
        """The rated values are hard bounds: a range may be narrowed in rig.toml, never widened past them."""
        rated = RigLimits()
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
    limits: RigLimits = RigLimits()
    loadcell: LoadCellConfig = LoadCellConfig()
    can_thermocouples: CanThermocoupleConfig = CanThermocoupleConfig()
    ni_thermocouples: NiThermocoupleConfig = NiThermocoupleConfig()
    camera: CameraConfig = CameraConfig()

    def wires(self) -> WireConfig:
        """The wire sections alone (a RigConfig's, for the simulator's processes)."""
        return WireConfig(**{f.name: getattr(self, f.name) for f in dataclasses.fields(WireConfig)})


def build_section(cls: type, raw: dict[str, Any], where: str) -> Any:
    """An instance of the dataclass ``cls`` from a TOML table; ConfigError names a bad key as [where].key.

    Types first, then each setting's `Allowed`, then the section's own ``check()`` (rules across keys)."""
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
        key = f"[{where}].{name}"
        if isinstance(current, Range):
            if not (isinstance(value, list) and len(value) == 2 and all(isinstance(v, int | float) for v in value)
                    and value[0] <= value[1]):
                raise ConfigError(f"{key} must be [low, high] in {current.unit}, got {value!r}")
            if not all(math.isfinite(v) and v >= 0 for v in value):
                raise ConfigError(f"{key} must be finite and >= 0 {current.unit}, got {value!r}")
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
            values[name] = _number(key, value, float)
        elif isinstance(current, bool | str | dict):
            if not isinstance(value, type(current)):
                raise ConfigError(f"{key} must be a {type(current).__name__}, got {value!r}")
            # a table's keys are each optional: merged over the defaults, and "" takes a default key out
            values[name] = {k: v for k, v in {**current, **value}.items() if v != ""} \
                if isinstance(current, dict) else value
        elif isinstance(current, int | float):
            values[name] = _number(key, value, type(current))
        else:
            values[name] = value
        check_value(key, values[name], known[name].metadata.get("allowed"))
    section = dataclasses.replace(default, **values)
    check = getattr(section, "check", None)
    if check is not None:
        check(where)
    return section


def _number(key: str, value: Any, kind: type) -> float | int:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{key} must be a number, got {value!r}")
    if kind is int and not float(value).is_integer():
        raise ConfigError(f"{key} must be a whole number, got {value!r}")
    return kind(value)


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

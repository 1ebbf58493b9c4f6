"""The S7-1200 data-block map: the single definition of offsets, types and units.

Used by the client driver (drivers.s7.client) and by the simulated PLC (plc_sim) alike.
The PLC program must hold these DBs with "optimized block access" OFF and PUT/GET
communication enabled in the CPU's protection settings, or the client cannot reach them.

DB10 RIG_CMD   written by the service: setpoints, commands, heartbeat
DB11 RIG_PAR   written by the service at set-up: PID gains, limits, watchdog timeout
DB12 RIG_ACT   written by the PLC: measurements, status and alarm bits, heartbeat echo
"""

from __future__ import annotations

import struct
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Literal

from snap7 import util

Kind = Literal["REAL", "INT", "UINT", "DINT", "UDINT", "BOOL"]
_SIZE = {"REAL": 4, "INT": 2, "UINT": 2, "DINT": 4, "UDINT": 4, "BOOL": 1}
_GET = {"REAL": util.get_real, "INT": util.get_int, "UINT": util.get_uint, "DINT": util.get_dint,
        "UDINT": util.get_udint}
_STRUCT = {"REAL": "f", "INT": "h", "UINT": "H", "DINT": "i", "UDINT": "I"}
_SET = {"REAL": util.set_real, "INT": util.set_int, "UINT": util.set_uint, "DINT": util.set_dint,
        "UDINT": util.set_udint}


@dataclass(frozen=True)
class Field:
    """One variable of a DB: byte offset (and bit for BOOL), S7 type, unit."""

    name: str
    offset: int
    kind: Kind
    unit: str
    doc: str
    bit: int = 0

    @property
    def size(self) -> int:
        return _SIZE[self.kind]

    def get(self, buf: bytearray | bytes) -> Any:
        if self.kind == "BOOL":
            return util.get_bool(buf, self.offset, self.bit)
        return _GET[self.kind](buf, self.offset)

    def pack(self, value: Any) -> bytearray:
        """The field's bytes alone, for a write at its offset (not for BOOL: it shares a byte)."""
        if self.kind == "BOOL":
            raise ValueError(f"{self.name} is a bit: write its whole byte")
        buf = bytearray(self.size)
        _SET[self.kind](buf, 0, float(value) if self.kind == "REAL" else int(value))
        return buf

    def set(self, buf: bytearray, value: Any) -> None:
        if self.kind == "BOOL":
            util.set_bool(buf, self.offset, self.bit, bool(value))
        elif self.kind == "REAL":
            _SET[self.kind](buf, self.offset, float(value))
        else:
            _SET[self.kind](buf, self.offset, int(value))


@dataclass(frozen=True)
class DataBlock:
    number: int
    name: str
    writer: Literal["service", "plc"]
    fields: tuple[Field, ...]

    @cached_property
    def size(self) -> int:
        return max(f.offset + f.size for f in self.fields)

    def field(self, name: str) -> Field:
        for f in self.fields:
            if f.name == name:
                return f
        raise KeyError(f"DB{self.number} {self.name} has no field {name!r}; fields: {', '.join(self.names)}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fields)

    @cached_property
    def _numbers(self) -> tuple[struct.Struct, tuple[Field, ...]]:
        """One big-endian struct over every non-BOOL field (BOOL bytes left as padding).

        The simulated PLC encodes DB12 every scan (288,000 times in an 8 h test): one
        struct call instead of a snap7.util call per field.
        """
        fields = tuple(sorted((f for f in self.fields if f.kind != "BOOL"), key=lambda f: f.offset))
        fmt, at = ">", 0
        for f in fields:
            fmt += "x" * (f.offset - at) + _STRUCT[f.kind]
            at = f.offset + f.size
        return struct.Struct(fmt), fields

    @cached_property
    def _packing(self) -> tuple[frozenset[str], tuple[tuple[str, type], ...]]:
        """Every field's name (a whole block's values hold them all), and the non-BOOL fields' names
        in the struct's order with the type each is packed as."""
        return frozenset(self.names), tuple((f.name, float if f.kind == "REAL" else int) for f in self._numbers[1])

    @cached_property
    def _bits(self) -> tuple[Field, ...]:
        return tuple(f for f in self.fields if f.kind == "BOOL")

    @cached_property
    def _bit_bytes(self) -> tuple[tuple[int, int, tuple[tuple[str, int], ...]], ...]:
        """Each byte holding BOOLs: (offset, mask of its mapped bits, ((name, bit), …))."""
        offsets = sorted({f.offset for f in self._bits})
        return tuple((at, sum(1 << f.bit for f in self._bits if f.offset == at),
                      tuple((f.name, f.bit) for f in self._bits if f.offset == at)) for at in offsets)

    def decode(self, buf: bytes | bytearray) -> dict[str, Any]:
        if len(buf) < self.size:
            raise ValueError(f"DB{self.number} {self.name}: {len(buf)} bytes, the map needs {self.size}")
        packer, fields = self._numbers
        values = dict(zip((f.name for f in fields), packer.unpack_from(buf), strict=True))
        for f in self._bits:
            values[f.name] = bool(buf[f.offset] >> f.bit & 1)
        return values

    def encode(self, values: Mapping[str, Any], buf: bytearray | None = None) -> bytearray:
        """Write ``values`` into ``buf`` (a new zeroed image if None); other fields keep their bytes."""
        buf = bytearray(self.size) if buf is None else buf
        names, casts = self._packing
        if names <= values.keys():   # the whole block: one struct call, bits by byte
            bit_bytes = []
            for at, mask, bits in self._bit_bytes:
                byte = buf[at] & ~mask & 0xFF
                for name, bit in bits:
                    if values[name]:
                        byte |= 1 << bit
                bit_bytes.append((at, byte))
            self._numbers[0].pack_into(buf, 0, *[cast(values[name]) for name, cast in casts])
            for at, byte in bit_bytes:
                buf[at] = byte
            return buf
        for name, value in values.items():
            self.field(name).set(buf, value)
        return buf


def _f(name: str, offset: int, kind: Kind, unit: str, doc: str, bit: int = 0) -> Field:
    return Field(name, offset, kind, unit, doc, bit)


COMMANDS = DataBlock(10, "RIG_CMD", "service", (
    _f("speed_setpoint_kmh", 0, "REAL", "km/h", "wheel speed setpoint"),
    _f("power_setpoint_w", 4, "REAL", "W", "motor driving-power setpoint (brake loop target)"),
    _f("force_setpoint_n", 8, "REAL", "N", "axle force setpoint (load loop target)"),
    _f("drive_on", 12, "BOOL", "", "run the drive at the speed setpoint", 0),
    _f("load_on", 12, "BOOL", "", "apply the axle load", 1),
    _f("brake_loop_on", 12, "BOOL", "", "close the braking-pressure loop on driving power", 2),
    _f("reset", 12, "BOOL", "", "acknowledge alarms (watchdog trip) on a rising edge", 3),
    _f("heartbeat", 14, "INT", "", "incremented by the service; the PLC watchdog watches it"),
))

PARAMETERS = DataBlock(11, "RIG_PAR", "service", (
    _f("brake_kp", 0, "REAL", "bar/W", "braking-pressure PID: proportional gain"),
    _f("brake_ki", 4, "REAL", "bar/(W·s)", "braking-pressure PID: integral gain"),
    _f("brake_kd", 8, "REAL", "bar·s/W", "braking-pressure PID: derivative gain"),
    _f("ppr_min_bar", 12, "REAL", "bar", "pressure regulator lower limit"),
    _f("ppr_max_bar", 16, "REAL", "bar", "pressure regulator upper limit (filter-regulator 3.5 bar)"),
    _f("load_kp", 20, "REAL", "%/N", "axle-load PID: proportional gain (PCV opening)"),
    _f("load_ki", 24, "REAL", "%/(N·s)", "axle-load PID: integral gain"),
    _f("load_kd", 28, "REAL", "%·s/N", "axle-load PID: derivative gain"),
    _f("force_deadband_n", 32, "REAL", "N", "DCV holds inside this band around the force setpoint"),
    _f("watchdog_timeout_s", 36, "REAL", "s", "heartbeat unchanged this long → brake released, load dropped"),
    _f("speed_ramp_kmh_per_s", 40, "REAL", "km/h/s", "drive acceleration ramp"),
))

MEASUREMENTS = DataBlock(12, "RIG_ACT", "plc", (
    _f("speed_kmh", 0, "REAL", "km/h", "measured wheel speed"),
    _f("driving_power_w", 4, "REAL", "W", "motor driving power"),
    _f("motor_torque_nm", 8, "REAL", "N·m", "motor torque"),
    _f("braking_pressure_bar", 12, "REAL", "bar", "measured braking pressure"),
    _f("axle_force_n", 16, "REAL", "N", "axle force from the load cell (WP231)"),
    _f("ppr_command_bar", 20, "REAL", "bar", "pressure regulator (VPPM) command"),
    _f("pcv_command_pct", 24, "REAL", "%", "proportional control valve opening"),
    _f("dcv_state", 28, "INT", "", "directional valve: -1 lowering load, 0 hold, 1 raising load"),
    _f("drive_running", 30, "BOOL", "", "drive enabled and at speed control", 0),
    _f("load_active", 30, "BOOL", "", "axle-load loop active", 1),
    _f("brake_loop_active", 30, "BOOL", "", "braking-pressure loop active", 2),
    _f("safe_state", 30, "BOOL", "", "brake released and load dropped by the PLC itself", 3),
    _f("alarm_watchdog", 31, "BOOL", "", "heartbeat stopped: PLC went to its safe state", 0),
    _f("alarm_ppr_saturated", 31, "BOOL", "", "pressure regulator at a limit", 1),
    _f("alarm_overload", 31, "BOOL", "", "axle force beyond the rig limit", 2),
    _f("alarm_drive_fault", 31, "BOOL", "", "drive reports a fault", 3),
    _f("heartbeat_echo", 32, "INT", "", "last heartbeat value the PLC saw"),
    _f("scan_count", 34, "UDINT", "", "PLC scan cycles since start"),
))

BLOCKS = (COMMANDS, PARAMETERS, MEASUREMENTS)
SETPOINT_FIELDS = {"speed_kmh": "speed_setpoint_kmh", "driving_power_w": "power_setpoint_w",
                   "axle_force_n": "force_setpoint_n"}
COMMAND_FIELDS = ("drive_on", "load_on", "brake_loop_on", "reset")

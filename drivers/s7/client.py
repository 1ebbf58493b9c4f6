"""Typed S7-1200 client over python-snap7 on the map of drivers.s7.dbmap.

Connection handling: a connect timeout (a TCP probe first, since snap7's connect has none of
its own), a receive timeout set on the socket (snap7 3.x ignores its RecvTimeout parameter),
reconnect with backoff through snap7's own auto_reconnect, and PlcUnavailable when that fails.
`link` (drivers.link) records when the link was lost and regained and when the PLC last
answered, for gap markers in the data and the protocol's monitors.
"""

from __future__ import annotations

import socket
import threading
from collections.abc import Callable
from typing import Any, TypeVar

import snap7
from snap7.error import S7ConnectionError, S7Error, S7ProtocolError, S7TimeoutError

from drivers.clock import REAL_CLOCK, Clock
from drivers.config import PlcConfig, SetpointRanges
from drivers.link import Link

from .dbmap import COMMAND_FIELDS, COMMANDS, MEASUREMENTS, PARAMETERS, SETPOINT_FIELDS, DataBlock

T = TypeVar("T")


class PlcError(Exception):
    """Something went wrong talking to the PLC."""


class PlcUnavailable(PlcError):
    """The PLC cannot be reached, after the configured reconnect attempts."""


class PlcMapError(PlcError):
    """The PLC answered but does not hold the data blocks of the map."""


class SetpointOutOfRange(ValueError):
    """A setpoint outside the configured rig limits; nothing was written."""


PlcLink = Link   # the PLC's S7 link (drivers.link)


class PlcClient:
    """Setpoints, commands, parameters, measurements and heartbeat of the rig's PLC."""

    def __init__(self, config: PlcConfig | None = None, limits: SetpointRanges | None = None,
                 clock: Clock = REAL_CLOCK) -> None:
        self.config = config or PlcConfig()
        self.limits = limits or SetpointRanges()
        self.clock = clock
        self.link = PlcLink()
        self._lock = threading.RLock()
        self._client: snap7.Client | None = None
        self._command_byte = bytearray(1)
        self._heartbeat = 0
        self.requests = {"read": 0, "write": 0}   # S7 round trips made (bench/protocol.py's wire floor)

    @property
    def address(self) -> str:
        return f"{self.config.host}:{self.config.port}"

    # -- connection -------------------------------------------------------------------------
    def connect(self) -> PlcClient:
        cfg = self.config
        with self._lock:
            try:
                with socket.create_connection((cfg.host, cfg.port), timeout=cfg.connect_timeout_s):
                    pass
            except OSError as exc:
                raise PlcUnavailable(f"PLC at {self.address} unreachable within "
                                     f"{cfg.connect_timeout_s:g} s: {exc}") from exc
            client = snap7.Client(
                auto_reconnect=True, max_retries=cfg.reconnect_attempts, retry_delay=cfg.reconnect_delay_s,
                backoff_factor=cfg.reconnect_backoff, max_delay=10 * cfg.reconnect_delay_s,
                on_disconnect=lambda: self.link.mark_lost(self.clock.now()),
                on_reconnect=self._on_reconnect,
            )
            try:
                client.connect(cfg.host, cfg.rack, cfg.slot, cfg.port)
            except S7Error as exc:
                raise PlcUnavailable(f"PLC at {self.address} refused the S7 connection "
                                     f"(rack {cfg.rack}, slot {cfg.slot}): {exc}") from exc
            self._client = client
            self._apply_timeout()
            self.link.mark_regained(self.clock.now())
            self.link.connected = True
            command = self._call(lambda c: c.db_read(COMMANDS.number, 0, COMMANDS.size), COMMANDS)
            self._command_byte[0] = command[COMMANDS.field("drive_on").offset]
            self._heartbeat = COMMANDS.field("heartbeat").get(command)
        return self

    def _apply_timeout(self) -> None:
        conn = self._client.connection if self._client is not None else None
        if conn is not None and conn.socket is not None:
            conn.timeout = self.config.read_timeout_s
            conn.socket.settimeout(self.config.read_timeout_s)

    def _on_reconnect(self) -> None:
        self._apply_timeout()  # a new socket carries snap7's 5 s default again; the link is back at the next answer

    def close(self) -> None:
        with self._lock:
            if self._client is not None:
                try:
                    self._client.disconnect()
                except S7Error:
                    pass
                self._client = None
            self.link.connected = False

    def __enter__(self) -> PlcClient:
        return self.connect()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _call(self, op: Callable[[snap7.Client], T], block: DataBlock) -> T:
        with self._lock:
            if self._client is None:
                raise PlcUnavailable(f"not connected to the PLC at {self.address}")
            try:
                result = op(self._client)
                self.link.answered(self.clock.now())
                return result
            except S7TimeoutError as exc:
                self.link.mark_lost(self.clock.now())
                raise PlcUnavailable(f"PLC at {self.address} did not answer within "
                                     f"{self.config.read_timeout_s:g} s") from exc
            except S7ProtocolError as exc:
                raise PlcMapError(
                    f"PLC at {self.address} refused access to DB{block.number} {block.name} ({exc}); the PLC "
                    f"program needs DB{block.number} of at least {block.size} bytes, not optimised, "
                    f"and PUT/GET enabled") from exc
            except (S7ConnectionError, S7Error, OSError) as exc:
                self.link.mark_lost(self.clock.now())
                down = self.link.down_for_s(self.clock.now())
                raise PlcUnavailable(f"PLC at {self.address} unreachable (down {down:.1f} s): {exc}") from exc

    def _write_field(self, block: DataBlock, name: str, value: Any) -> None:
        f = block.field(name)
        buf = f.pack(value)
        self.requests["write"] += 1
        self._call(lambda c: c.db_write(block.number, f.offset, buf), block)

    # -- writes -----------------------------------------------------------------------------
    def write_setpoints(self, *, speed_kmh: float | None = None, driving_power_w: float | None = None,
                        axle_force_n: float | None = None) -> None:
        """Write the given setpoints; all are checked against the rig limits before any is written."""
        given = {"speed_kmh": speed_kmh, "driving_power_w": driving_power_w, "axle_force_n": axle_force_n}
        given = {k: v for k, v in given.items() if v is not None}
        checked = {}
        for name, value in given.items():
            try:
                checked[name] = getattr(self.limits, name).check(name, value)
            except ValueError as exc:
                raise SetpointOutOfRange(f"{exc}; nothing was written") from None
        with self._lock:
            for name, value in checked.items():
                self._write_field(COMMANDS, SETPOINT_FIELDS[name], value)

    def write_commands(self, **flags: bool) -> None:
        """Set command bits (drive_on, load_on, brake_loop_on, reset) in one byte write."""
        unknown = set(flags) - set(COMMAND_FIELDS)
        if unknown:
            raise ValueError(f"unknown command(s) {sorted(unknown)}; valid: {', '.join(COMMAND_FIELDS)}")
        with self._lock:
            image = bytearray(COMMANDS.size)
            image[COMMANDS.field("drive_on").offset] = self._command_byte[0]
            COMMANDS.encode(flags, image)
            offset = COMMANDS.field("drive_on").offset
            byte = bytearray(image[offset:offset + 1])
            self.requests["write"] += 1
            self._call(lambda c: c.db_write(COMMANDS.number, offset, byte), COMMANDS)
            self._command_byte[0] = byte[0]

    def write_parameters(self, **values: float) -> None:
        """PID gains and limits (DB11); unknown names are refused before anything is written."""
        for name in values:
            PARAMETERS.field(name)
        with self._lock:
            for name, value in values.items():
                self._write_field(PARAMETERS, name, value)

    def beat(self) -> int:
        """Advance the heartbeat the PLC watchdog watches; returns the value written."""
        with self._lock:
            value = (self._heartbeat + 1) % 32768
            self._write_field(COMMANDS, "heartbeat", value)
            self._heartbeat = value
            return value

    # -- reads ------------------------------------------------------------------------------
    def read_block(self, block: DataBlock) -> dict[str, Any]:
        self.requests["read"] += 1
        raw = self._call(lambda c: c.db_read(block.number, 0, block.size), block)
        values = block.decode(raw)
        values["t_s"] = self.clock.now()
        return values

    def read_measurements(self) -> dict[str, Any]:
        """Every measurement and status bit of DB12 in one round trip, stamped with the clock."""
        return self.read_block(MEASUREMENTS)

    def read_commands(self) -> dict[str, Any]:
        return self.read_block(COMMANDS)

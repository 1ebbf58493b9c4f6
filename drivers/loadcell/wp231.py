"""SIWAREX WP231 axle-load reading over Modbus TCP, on the register map of the rig config.

The register address, data type, word order and scale are the site's (LoadCellConfig): the
same encode/decode serves this client and the simulator's server. A lost connection is
reported in the sample (``ok`` False with the reason) and retried on the next read, not raised.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from pymodbus.client import ModbusTcpClient
from pymodbus.exceptions import ModbusException

from drivers.clock import REAL_CLOCK, Clock
from drivers.config import LOADCELL_DATA_TYPES, LOADCELL_REGISTER_TYPES, LoadCellConfig
from drivers.link import Link

logging.getLogger("pymodbus").setLevel(logging.CRITICAL)  # it logs each refused connect as an error

_TYPES = {t: ModbusTcpClient.DATATYPE[t.upper()] for t in LOADCELL_DATA_TYPES}


def _datatype(config: LoadCellConfig) -> ModbusTcpClient.DATATYPE:
    try:
        return _TYPES[config.data_type]
    except KeyError:
        raise ValueError(f"loadcell.data_type {config.data_type!r} is not one of {', '.join(_TYPES)}") from None


def register_count(config: LoadCellConfig) -> int:
    return _datatype(config).value[1]


def decode_force_n(config: LoadCellConfig, registers: list[int]) -> float:
    """Axle force (N) from the process-value registers."""
    value = ModbusTcpClient.convert_from_registers(registers, _datatype(config), word_order=config.word_order)
    return float(value) * config.scale


def encode_force_n(config: LoadCellConfig, force_n: float) -> list[int]:
    """The registers a WP231 would hold for ``force_n`` (for the simulator)."""
    raw = force_n / config.scale
    if config.data_type != "float32":
        raw = int(round(raw))
    return ModbusTcpClient.convert_to_registers(raw, _datatype(config), word_order=config.word_order)


@dataclass(frozen=True)
class LoadCellSample:
    t_s: float
    force_n: float
    ok: bool
    error: str | None = None


class LoadCell:
    """Reads the axle force; `link` (drivers.link) says whether, and since when, it is silent."""

    def __init__(self, config: LoadCellConfig | None = None, clock: Clock = REAL_CLOCK) -> None:
        self.config = config or LoadCellConfig()
        _datatype(self.config)
        if self.config.register_type not in LOADCELL_REGISTER_TYPES:
            raise ValueError(f"loadcell.register_type must be holding or input, got {self.config.register_type!r}")
        self.clock = clock
        self.link = Link()
        self.requests = 0   # Modbus reads made
        self._client = ModbusTcpClient(self.config.host, port=self.config.port, timeout=self.config.timeout_s,
                                       retries=0, reconnect_delay=0)

    @property
    def address(self) -> str:
        return f"{self.config.host}:{self.config.port} device {self.config.device_id}"

    @property
    def online(self) -> bool:
        return self.link.connected

    @property
    def lost_at(self) -> float | None:
        return self.link.lost_at

    def close(self) -> None:
        self._client.close()
        self.link.connected = False

    def __enter__(self) -> LoadCell:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _offline(self, reason: str) -> LoadCellSample:
        now = self.clock.now()
        self.link.mark_lost(now)
        self._client.close()
        return LoadCellSample(now, math.nan, False, f"load cell at {self.address}: {reason}")

    def read_registers(self) -> list[int] | None:
        """The raw registers of the process value (None when they cannot be read): for commissioning."""
        cfg = self.config
        read = self._client.read_holding_registers if cfg.register_type == "holding" else \
            self._client.read_input_registers
        try:
            response = read(cfg.register, count=register_count(cfg), device_id=cfg.device_id)
        except ModbusException:
            return None
        return None if response.isError() else list(response.registers)

    def read(self) -> LoadCellSample:
        cfg = self.config
        if not self._client.connected and not self._client.connect():
            return self._offline("no connection")
        read = self._client.read_holding_registers if cfg.register_type == "holding" else \
            self._client.read_input_registers
        self.requests += 1
        try:
            response = read(cfg.register, count=register_count(cfg), device_id=cfg.device_id)
        except ModbusException as exc:
            return self._offline(f"connection lost ({exc})")
        if response.isError():
            return self._offline(f"refused the read of {cfg.register_type} register {cfg.register} "
                                 f"({response}); check the register map in the rig config")
        force = decode_force_n(cfg, response.registers)
        now = self.clock.now()
        self.link.answered(now)
        return LoadCellSample(now, force, True)

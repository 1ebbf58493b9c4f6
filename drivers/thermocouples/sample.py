"""What every thermocouple source yields: a timestamped reading per channel with a status."""

from __future__ import annotations

import enum
import math
from typing import NamedTuple, Protocol

from drivers.config import THERMOCOUPLE_NAMES

THERMOCOUPLES = THERMOCOUPLE_NAMES   # the rig's junctions, in the order they are logged (drivers.config)


class TcStatus(enum.Enum):
    OK = "ok"
    COLD_JUNCTION_ERROR = "cold_junction_error"
    OPEN_CIRCUIT = "open_circuit"
    OUT_OF_RANGE = "out_of_range"
    STALE = "stale"              # no reading within the source's timeout
    FROZEN = "frozen"            # no change beyond noise for too long
    IMPLAUSIBLE = "implausible"  # a jump or a value the rig cannot produce


class TcSample(NamedTuple):
    """Immutable; a NamedTuple rather than a frozen dataclass, which takes 2–3 times as long to
    build (three of these every 0.1 s of a test)."""

    t_s: float
    channel: str
    temperature_c: float
    status: TcStatus
    cold_junction_c: float = math.nan
    detail: str = ""

    @property
    def ok(self) -> bool:
        return self.status is TcStatus.OK

    def flagged(self, status: TcStatus, detail: str) -> TcSample:
        return self._replace(status=status, detail=detail)


class ThermocoupleSource(Protocol):
    """A thermocouple acquisition chain (CAN module, NI-DAQmx, …)."""

    channels: tuple[str, ...]

    def read(self) -> dict[str, TcSample]: ...

    def close(self) -> None: ...

"""The thermocouple module's side of the CAN wire: frames encoded on the module's DBC layout."""

from __future__ import annotations

from collections.abc import Mapping

from drivers.config import CanThermocoupleConfig
from drivers.pycan import can
from drivers.thermocouples.canmod import HR_BOTTOM, HR_TOP, STANDARD, module_layout

STATUS_CODE = {"ok": 0, "cold_junction_error": 1, "open_circuit": 2, "out_of_range": 3}
Payload = tuple[int, bytes]   # (CAN id, data): one frame as it goes on the bus


class SentFrame(can.Message):
    """A frame made for one send, whose data nobody changes after: python-can's virtual bus deep-copies
    each message for each receiver (its guard against a sender that reuses and changes one), which was
    about a seventh of the in-process simulator's scan (`bench/protocol.py --in-process`: 120 → 104
    µs a scan). This frame is its own copy; the bus still sets its timestamp, channel and receive flag,
    the same for every receiver."""

    __slots__ = ()

    def __deepcopy__(self, memo: dict | None) -> SentFrame:
        return self


class CanModuleSender:
    """Sends what a CANmod.temp would for given connector readings: in standard mode one frame of
    all four connectors at 1 °C, in high-resolution mode the top (TL, TR) and bottom (BL, BR) frames.
    The layout (DBC and IDs) is the reader's: ``config`` as in rig.toml."""

    def __init__(self, bus: can.BusABC, high_resolution: bool = True,
                 config: CanThermocoupleConfig | None = None) -> None:
        self.bus = bus
        self.high_resolution = high_resolution
        layout = module_layout(config or CanThermocoupleConfig())
        self._frames = [layout.frames[n] for n in ((HR_TOP, HR_BOTTOM) if high_resolution else (STANDARD,))]
        # the simulator's socketcand server takes a frame's id and data as they are (the 10 Hz path: no
        # can.Message made only to be taken apart again); a python-can bus takes messages
        self._send_payload = getattr(bus, "send_payload", None)

    def payloads(self, readings: Mapping[str, tuple[float, str]], cold_junction_c: float) -> list[Payload]:
        """``readings``: {connector: (°C, status name)}; a connector not given reads open circuit."""
        coded = {c: (temp if status == "ok" else 0.0, STATUS_CODE[status]) for c, (temp, status) in readings.items()}
        return [(f.frame_id, f.encode(coded, cold_junction_c)) for f in self._frames]

    def send(self, readings: Mapping[str, tuple[float, str]], cold_junction_c: float,
             timestamp: float = 0.0) -> list[Payload]:
        """Sends the frames; returns them as (CAN id, data)."""
        payloads = self.payloads(readings, cold_junction_c)
        if self._send_payload is not None:
            for frame_id, data in payloads:
                self._send_payload(frame_id, data, timestamp)
        else:
            for frame_id, data in payloads:
                self.bus.send(SentFrame(arbitration_id=frame_id, data=data, is_extended_id=False,
                                        timestamp=timestamp))
        return payloads

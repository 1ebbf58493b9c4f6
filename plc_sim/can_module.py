"""The thermocouple module's side of the CAN wire: frames encoded on the module's DBC layout."""

from __future__ import annotations

from collections.abc import Mapping

from drivers.config import CanThermocoupleConfig
from drivers.pycan import can
from drivers.thermocouples.canmod import HR_BOTTOM, HR_TOP, STANDARD, module_layout

STATUS_CODE = {"ok": 0, "cold_junction_error": 1, "open_circuit": 2, "out_of_range": 3}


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

    def frames(self, readings: Mapping[str, tuple[float, str]], cold_junction_c: float,
               timestamp: float = 0.0) -> list[can.Message]:
        """``readings``: {connector: (°C, status name)}; a connector not given reads open circuit."""
        coded = {c: (temp if status == "ok" else 0.0, STATUS_CODE[status]) for c, (temp, status) in readings.items()}
        return [can.Message(arbitration_id=f.frame_id, data=f.encode(coded, cold_junction_c), is_extended_id=False,
                            timestamp=timestamp) for f in self._frames]

    def send(self, readings: Mapping[str, tuple[float, str]], cold_junction_c: float,
             timestamp: float = 0.0) -> list[can.Message]:
        """Sends the frames; returns them."""
        msgs = self.frames(readings, cold_junction_c, timestamp)
        for msg in msgs:
            self.bus.send(msg)
        return msgs

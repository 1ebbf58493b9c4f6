"""The thermocouple module's side of the CAN wire: frames encoded on the shipped DBC."""

from __future__ import annotations

from collections.abc import Mapping

import can

from drivers.thermocouples.canmod import CHANNELS, HIGH_RES, codec, database, standard_message

STATUS_CODE = {"ok": 0, "cold_junction_error": 1, "open_circuit": 2, "out_of_range": 3}


def _clip(value: float, low: float, high: float) -> float:
    return min(max(value, low), high)


class CanModuleSender:
    """Sends what a CANmod.temp would for given channel readings: in standard mode one frame of
    all four channels at 1 °C, in high-resolution mode two frames of two channels each."""

    def __init__(self, bus: can.BusABC, high_resolution: bool = True) -> None:
        self.bus = bus
        self.high_resolution = high_resolution
        if high_resolution:
            names = list(HIGH_RES.items())
            self._groups = [(codec(database().get_message_by_name(n).frame_id), chs) for n, chs in names]
            self._cj_range = (-256.0, 255.0)
        else:
            self._groups = [(codec(standard_message().frame_id), CHANNELS)]
            self._cj_range = (-128.0, 127.0)
        # the signal names of each channel, built once (this runs 10 times a simulated second)
        self._names = {ch: (f"Ch{ch}Status", f"Ch{ch}Temp") for ch in CHANNELS}

    def frames(self, readings: Mapping[int, tuple[float, str]], cold_junction_c: float,
               timestamp: float = 0.0) -> list[can.Message]:
        cj = _clip(cold_junction_c, *self._cj_range)
        out = []
        for frame, channels in self._groups:
            values: dict[str, float] = {"CJTemp": cj}
            for ch in channels:
                temp, status = readings.get(ch, (0.0, "open_circuit"))
                status_name, temp_name = self._names[ch]
                values[status_name] = STATUS_CODE[status]
                values[temp_name] = _clip(temp, -2048, 2047) if status == "ok" else 0.0
            out.append(can.Message(arbitration_id=frame.frame_id, data=frame.encode(values), is_extended_id=False,
                                   timestamp=timestamp))
        return out

    def send(self, readings: Mapping[int, tuple[float, str]], cold_junction_c: float, timestamp: float = 0.0) -> None:
        for msg in self.frames(readings, cold_junction_c, timestamp):
            self.bus.send(msg)

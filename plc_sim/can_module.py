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

    def frames(self, readings: Mapping[int, tuple[float, str]], cold_junction_c: float) -> list[can.Message]:
        if self.high_resolution:
            groups = [(database().get_message_by_name(name), channels, 1 / 128)
                      for name, channels in HIGH_RES.items()]
            cj = _clip(cold_junction_c, -256, 255)
        else:
            groups = [(standard_message(), CHANNELS, 1.0)]
            cj = round(_clip(cold_junction_c, -128, 127))
        out = []
        for message, channels, step in groups:
            values: dict[str, float] = {"CJTemp": cj}
            for ch in channels:
                temp, status = readings.get(ch, (0.0, "open_circuit"))
                values[f"Ch{ch}Status"] = STATUS_CODE[status]
                value = _clip(temp if status == "ok" else 0.0, -2048, 2047)
                values[f"Ch{ch}Temp"] = round(value / step) * step
            data = codec(message.frame_id).encode(values)
            out.append(can.Message(arbitration_id=message.frame_id, data=data, is_extended_id=False))
        return out

    def send(self, readings: Mapping[int, tuple[float, str]], cold_junction_c: float) -> None:
        for msg in self.frames(readings, cold_junction_c):
            self.bus.send(msg)

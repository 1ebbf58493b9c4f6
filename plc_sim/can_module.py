"""The thermocouple module's side of the CAN wire: frames encoded on the shipped DBC."""

from __future__ import annotations

from collections.abc import Mapping

import can

from drivers.thermocouples.canmod import CHANNELS, high_res_message, standard_message

STATUS_CODE = {"ok": 0, "cold_junction_error": 1, "open_circuit": 2, "out_of_range": 3}


def _clip(value: float, low: float, high: float) -> float:
    return min(max(value, low), high)


class CanModuleSender:
    """Sends what a CANmod.temp would for given channel readings: the standard frame (1 °C) and,
    if enabled, one high-resolution frame per channel."""

    def __init__(self, bus: can.BusABC, high_resolution: bool = True) -> None:
        self.bus = bus
        self.high_resolution = high_resolution

    def frames(self, readings: Mapping[int, tuple[float, str]], cold_junction_c: float) -> list[can.Message]:
        std, hi = standard_message(), high_res_message()
        values: dict[str, float] = {"CJTemp": round(_clip(cold_junction_c, -128, 127))}
        for ch in CHANNELS:
            temp, status = readings.get(ch, (0.0, "open_circuit"))
            values[f"Ch{ch}Status"] = STATUS_CODE[status]
            values[f"Ch{ch}Temp"] = round(_clip(temp if status == "ok" else 0.0, -2048, 2047))
        out = [can.Message(arbitration_id=std.frame_id, data=std.encode(values), is_extended_id=False)]
        if self.high_resolution:
            for ch, (temp, status) in readings.items():
                data = hi.encode({"Channel": ch, "Status": STATUS_CODE[status],
                                  "Temp": _clip(temp if status == "ok" else 0.0, -2048, 65535),
                                  "CJTemp": _clip(cold_junction_c, -256, 255)})
                out.append(can.Message(arbitration_id=hi.frame_id, data=data, is_extended_id=False))
        return out

    def send(self, readings: Mapping[int, tuple[float, str]], cold_junction_c: float) -> None:
        for msg in self.frames(readings, cold_junction_c):
            self.bus.send(msg)

"""SCXI-1102 / SCXI-1303 thermocouples through NI-DAQmx (optional extra ``rig-daq[ni]``).

Imported lazily: without nidaqmx, or without the NI driver on the machine, constructing the
source raises NiDaqUnavailable with what to install; nothing else in rig-daq needs NI.
The cold junction is the SCXI-1303's own sensor (a scannable channel), not DAQmx's default
constant of 25 °C; it is read as a channel of its own in the same task (DAQmx's built-in sensor
channel, which on SCXI is the CJC sensor) and reported with every sample, so the ambient the run
records and the model's estimate start from the rig's own, not an assumed 25 °C.
"""

from __future__ import annotations

import math

from drivers.clock import REAL_CLOCK, Clock
from drivers.config import NiThermocoupleConfig

from .sample import TcSample, TcStatus
from .typej import RANGE_C


class NiDaqUnavailable(RuntimeError):
    """NI-DAQmx (the Python package or the driver) is not there."""


class NiThermocouples:
    def __init__(self, config: NiThermocoupleConfig | None = None, clock: Clock = REAL_CLOCK) -> None:
        self.config = config or NiThermocoupleConfig()
        self.channels = tuple(self.config.channels)
        self.clock = clock
        try:
            import nidaqmx
            from nidaqmx.constants import CJCSource, TemperatureUnits, ThermocoupleType
        except ImportError:
            raise NiDaqUnavailable("NI-DAQmx support is not installed: pip install 'rig-daq[ni]' "
                                   "(and NI-DAQmx from NI on the lab PC)") from None
        try:
            self._task = nidaqmx.Task()
        except nidaqmx.errors.DaqNotFoundError as exc:
            raise NiDaqUnavailable(f"the NI-DAQmx driver is not installed on this machine ({exc}); "
                                   "install NI-DAQmx, or use the CAN thermocouple module") from None
        low, high = RANGE_C
        for physical in self.config.channels.values():
            self._task.ai_channels.add_ai_thrmcpl_chan(
                physical, min_val=low, max_val=high, units=TemperatureUnits.DEG_C,
                thermocouple_type=ThermocoupleType.J, cjc_source=CJCSource.SCANNABLE_CHANNEL,
                cjc_channel=self.config.cold_junction_channel)
        self._task.ai_channels.add_ai_temp_built_in_sensor_chan(self.config.cold_junction_channel,
                                                                units=TemperatureUnits.DEG_C)

    def read(self) -> dict[str, TcSample]:
        values = self._task.read()
        return samples(self.channels, values if isinstance(values, list) else [values], self.clock.now())

    def close(self) -> None:
        self._task.close()


def samples(channels: tuple[str, ...], values: list[float], now: float) -> dict[str, TcSample]:
    """One DAQmx read (the thermocouples in order, then the cold junction) as samples."""
    *temperatures, cold_junction = values
    cj = float(cold_junction) if math.isfinite(cold_junction) else math.nan
    low, high = RANGE_C
    out = {}
    for name, value in zip(channels, temperatures, strict=True):
        if not math.isfinite(value) or not low <= value <= high:
            out[name] = TcSample(now, name, math.nan, TcStatus.OPEN_CIRCUIT if not math.isfinite(value)
                                 else TcStatus.OUT_OF_RANGE, cj, detail=f"DAQmx read {value}")
        else:
            out[name] = TcSample(now, name, float(value), TcStatus.OK, cj)
    return out

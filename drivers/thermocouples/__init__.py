"""Thermocouples: J-type conversion, sources (CAN module, NI-DAQmx) and channel checks."""

from .canmod import CanThermocouples
from .health import ChannelHealth, HealthLimits
from .sample import THERMOCOUPLES, TcSample, TcStatus, ThermocoupleSource

__all__ = ["THERMOCOUPLES", "CanThermocouples", "ChannelHealth", "HealthLimits", "TcSample", "TcStatus",
           "ThermocoupleSource"]

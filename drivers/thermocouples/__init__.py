"""Thermocouples: J-type conversion, sources (CAN module, NI-DAQmx) and channel checks."""

from .canmod import CanThermocouples
from .health import ChannelHealth, HealthLimits
from .sample import TcSample, TcStatus, ThermocoupleSource

__all__ = ["CanThermocouples", "ChannelHealth", "HealthLimits", "TcSample", "TcStatus", "ThermocoupleSource"]

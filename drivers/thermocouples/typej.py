"""J-type thermocouple EMF ⇄ °C on NIST ITS-90, with cold-junction compensation.

Through `thermocouple-its90`, which inverts the exact NIST reference function (Newton refinement),
so no truncated polynomial error is added; outside the J range (−210…1200 °C) it raises RangeError.
"""

from __future__ import annotations

from thermocouple_its90 import RangeError, TypeJ

RANGE_C = TypeJ.range


def emf_mv(hot_c: float, cold_junction_c: float = 0.0) -> float:
    """EMF (mV) a J junction at ``hot_c`` gives against a reference junction at ``cold_junction_c``."""
    return TypeJ.emf(hot_c, reference=cold_junction_c)


def temperature_c(emf: float, cold_junction_c: float = 0.0) -> float:
    """Hot-junction temperature (°C) from a measured EMF (mV) and the cold-junction temperature."""
    return TypeJ.temperature(emf, reference=cold_junction_c)


__all__ = ["RANGE_C", "RangeError", "emf_mv", "temperature_c"]

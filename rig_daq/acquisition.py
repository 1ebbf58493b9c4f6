"""The rig's devices on one clock: PLC, thermocouples, load cell, camera exports.

`connect_rig` opens the drivers named in a RigConfig. The simulated rig is assembled by the
simulator's own harness (`plc_sim.harness.simulated_rig`): rig_daq knows nothing of its test double.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from drivers.camera.watcher import ExportWatcher
from drivers.clock import REAL_CLOCK, Clock
from drivers.config import RigConfig
from drivers.loadcell import LoadCell
from drivers.s7 import PlcClient
from drivers.thermocouples import CanThermocouples, ThermocoupleSource


@dataclass
class RigIO:
    clock: Clock
    plc: PlcClient
    thermocouples: ThermocoupleSource
    loadcell: LoadCell
    camera: ExportWatcher
    config: RigConfig
    simulator: Any = None   # the simulator's handle when simulated (plc_sim.harness): faults, snapshot()

    def close(self) -> None:
        for part in (self.plc, self.thermocouples, self.loadcell):
            try:
                part.close()
            except Exception:  # closing must not hide the run's own outcome
                pass


def _thermocouples(config: RigConfig, clock: Clock) -> ThermocoupleSource:
    if config.protocol.thermocouple_source == "ni":
        from drivers.thermocouples.nidaq import NiThermocouples

        return NiThermocouples(config.ni_thermocouples, clock=clock)
    if config.protocol.thermocouple_source != "can":
        raise ValueError(f"protocol.thermocouple_source must be can or ni, got {config.protocol.thermocouple_source!r}")
    return CanThermocouples(config.can_thermocouples, clock=clock)


def connect_rig(config: RigConfig, clock: Clock = REAL_CLOCK) -> RigIO:
    """Open every device of ``config``; the PLC must answer (PlcUnavailable otherwise)."""
    plc = PlcClient(config.plc, config.limits, clock).connect()
    try:
        tcs = _thermocouples(config, clock)
    except Exception:
        plc.close()
        raise
    return RigIO(clock, plc, tcs, LoadCell(config.loadcell, clock), ExportWatcher(config.camera, clock), config)

"""The rig's drivers opened on one clock: PLC, thermocouples, load cell, camera exports.

`connect_rig` opens the drivers named in a RigConfig (the lab's, or the simulator's loopback
addresses: `rig_daq.rig`). `devices` wraps them for the acquisition loop.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from drivers.camera.regions import TyreGeometry
from drivers.camera.watcher import ExportWatcher
from drivers.clock import REAL_CLOCK, Clock
from drivers.loadcell import LoadCell
from drivers.s7 import PlcClient
from drivers.thermocouples import CanThermocouples, ThermocoupleSource
from rig_daq.config import RigConfig

from .devices import Camera, Device, LoadCellDevice, Plc, ThermocoupleDevice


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
    """The source [protocol] thermocouple_source names (rig_daq.config allows can and ni)."""
    if config.protocol.thermocouple_source == "ni":
        from drivers.thermocouples.nidaq import NiThermocouples  # the optional extra, only when chosen

        return NiThermocouples(config.ni_thermocouples, clock=clock)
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


def devices(io: RigIO, t0: float) -> tuple[Device, ...]:
    """The devices the acquisition loop samples, in the order it reads them each second."""
    return (ThermocoupleDevice(io.thermocouples), Plc(io.plc, t0), LoadCellDevice(io.loadcell, t0),
            Camera(io.camera, TyreGeometry.from_config(io.config.camera), t0))

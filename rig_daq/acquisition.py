"""The rig's devices on one clock: PLC, thermocouples, load cell, camera exports.

`connect_rig` opens the drivers named in a RigConfig; `simulated_rig` first starts the
in-process simulator (plc_sim, imported only then) on free loopback ports and points the
drivers at it, so every value still crosses a real socket or bus.
"""

from __future__ import annotations

import dataclasses
import socket
import tempfile
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from drivers.camera.watcher import ExportWatcher
from drivers.clock import REAL_CLOCK, Clock
from drivers.config import CameraConfig, RigConfig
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
    simulator: Any = None   # the SimulatedRig when simulated, for fault injection in tests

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


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass(frozen=True)
class SimSettings:
    wheel: str = "dual-steel"
    dof: int = 4
    ambient_c: float = 25.0
    seed: int = 0
    camera_size: tuple[int, int] = (160, 120)   # smaller than a T640 frame: 960 images in seconds
    camera_raw_format: str = "raw"
    speed: float | None = None                  # None: lockstep, flat out; else at most × real time


@contextmanager
def simulated_rig(base: RigConfig | None = None, settings: SimSettings | None = None) -> Iterator[RigIO]:
    """The in-process simulator and the drivers connected to it."""
    from plc_sim.clock import PacedSimClock, SimClock
    from plc_sim.rig import SimOptions, SimulatedRig, scaled_camera

    base = base or RigConfig()
    settings = settings or SimSettings()
    with tempfile.TemporaryDirectory(prefix="rig-daq-sim-") as export_dir:
        width, height = settings.camera_size
        camera = scaled_camera(dataclasses.replace(CameraConfig(), export_dir=export_dir), width, height)
        channel = f"rig-daq-{uuid.uuid4().hex[:8]}"
        config = dataclasses.replace(
            base,
            plc=dataclasses.replace(base.plc, host="127.0.0.1", port=_free_port(), read_timeout_s=0.5,
                                    reconnect_attempts=2, reconnect_delay_s=0.1),
            loadcell=dataclasses.replace(base.loadcell, host="127.0.0.1", port=_free_port(), timeout_s=0.5),
            can_thermocouples=dataclasses.replace(base.can_thermocouples, interface="virtual", channel=channel,
                                                  options={}),
            camera=camera,
            protocol=dataclasses.replace(base.protocol, thermocouple_source="can"),
        )
        rig = SimulatedRig(config, SimOptions(
            wheel=settings.wheel, dof=settings.dof, ambient_c=settings.ambient_c, seed=settings.seed,
            camera_size=settings.camera_size, camera_raw_format=settings.camera_raw_format, can_channel=channel))
        clock = PacedSimClock(rig, settings.speed) if settings.speed else SimClock(rig)
        try:
            io = connect_rig(config, clock)
            io.simulator = rig
            try:
                yield io
            finally:
                io.close()
        finally:
            rig.close()

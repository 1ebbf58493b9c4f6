"""The rig's devices on one clock: PLC, thermocouples, load cell, camera exports.

`connect_rig` opens the drivers named in a RigConfig; `simulated_rig` first starts the
in-process simulator (plc_sim, imported only then) on free loopback ports and points the
drivers at it, so every value still crosses a real socket or bus.
"""

from __future__ import annotations

import dataclasses
import os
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


def free_port() -> int:
    """A free TCP port on 127.0.0.1 (for the simulator's servers)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# What the service simulates unless told otherwise: a 160×120 camera stored raw, so that the 960
# images of an 8 h test take seconds (plc_sim's own default is the T640's 640×480 PNG).
SERVICE_SIM_DEFAULTS = {"camera_size": (160, 120), "camera_raw_format": "raw"}


@contextmanager
def simulated_rig(base: RigConfig | None = None, speed: float | None = None, process: bool = False,
                  **options: Any) -> Iterator[RigIO]:
    """The simulator and the drivers connected to it.

    ``options`` are plc_sim.rig.SimOptions fields (wheel, dof, ambient_c, seed, …); ``speed`` None
    runs lockstep flat out, otherwise at most ×speed real time. ``process`` runs the simulator in
    processes of its own (plc_sim.process; POSIX only, elsewhere it stays in-process), CAN then
    over loopback socketcand; ``io.simulator`` is then a plc_sim.process.RemoteRig (faults and
    snapshot()), else the SimulatedRig itself.
    """
    from plc_sim.rig import SimOptions, scaled_camera

    base = base or RigConfig()
    options = {**SERVICE_SIM_DEFAULTS, **options}
    process = process and os.name == "posix"
    with tempfile.TemporaryDirectory(prefix="rig-daq-sim-") as export_dir:
        width, height = options["camera_size"]
        camera = scaled_camera(dataclasses.replace(CameraConfig(), export_dir=export_dir), width, height)
        if process:
            can_port = free_port()
            can = dataclasses.replace(base.can_thermocouples, interface="socketcand", channel="can0",
                                      options={"host": "127.0.0.1", "port": can_port})
            options.update(can_interface="socketcand", can_channel=str(can_port))
        else:
            channel = f"rig-daq-{uuid.uuid4().hex[:8]}"
            can = dataclasses.replace(base.can_thermocouples, interface="virtual", channel=channel, options={})
            options.update(can_channel=channel)
        config = dataclasses.replace(
            base,
            plc=dataclasses.replace(base.plc, host="127.0.0.1", port=free_port(), read_timeout_s=0.5,
                                    reconnect_attempts=2, reconnect_delay_s=0.1),
            loadcell=dataclasses.replace(base.loadcell, host="127.0.0.1", port=free_port(), timeout_s=0.5),
            can_thermocouples=can,
            camera=camera,
            protocol=dataclasses.replace(base.protocol, thermocouple_source="can"),
        )
        with _simulator(config, SimOptions(**options), speed, process) as (rig, clock):
            io = connect_rig(config, clock)
            io.simulator = rig
            try:
                if process:
                    rig.run()
                yield io
            finally:
                io.close()


@contextmanager
def _simulator(config: RigConfig, options: Any, speed: float | None, process: bool) -> Iterator[tuple[Any, Clock]]:
    if process:
        from plc_sim.process import ProcessSimClock, RemoteRig

        with RemoteRig(config, options) as remote:
            yield remote, ProcessSimClock(remote, speed)
        return
    from plc_sim.clock import PacedSimClock, SimClock
    from plc_sim.rig import SimulatedRig

    with SimulatedRig(config, options) as rig:
        yield rig, PacedSimClock(rig, speed) if speed else SimClock(rig)

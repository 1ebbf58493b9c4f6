"""The simulated rig on free loopback ports, and the drivers' sections pointed at it: what `--sim`
starts (the CLI, the service, the tests, the benches). Every value still crosses a real socket or
bus; the product composes its drivers on top (`rig_daq.rig.simulated`).
"""

from __future__ import annotations

import dataclasses
import os
import socket
import tempfile
import uuid
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from typing import Any

from drivers.clock import Clock
from drivers.config import CameraConfig, WireConfig

from .rig import SimOptions, scaled_camera
from .rig_toml import WIRE_TIMEOUT_S


def free_port() -> int:
    """A free TCP port on 127.0.0.1 (for the simulator's servers)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# What the service simulates unless told otherwise: a 160×120 camera stored raw, so that the 960
# images of an 8 h test take seconds (plc_sim's own default is the T640's 640×480 PNG).
SERVICE_SIM_DEFAULTS = {"camera_size": (160, 120), "camera_raw_format": "raw"}


@dataclass
class Simulator:
    """A running simulated rig: the wires to reach it, its handle (faults, snapshot()) and its clock."""

    wires: WireConfig
    rig: Any            # plc_sim.rig.SimulatedRig, or plc_sim.process.RemoteRig with ``process``
    clock: Clock
    process: bool

    def start(self) -> None:
        """Let the simulator's processes run (once the drivers are connected)."""
        if self.process:
            self.rig.run()


@contextmanager
def simulator(base: WireConfig | None = None, speed: float | None = None, process: bool = False,
              realtime: bool = False, **options: Any) -> Iterator[Simulator]:
    """The simulator on loopback, and ``base``'s wire sections pointed at it.

    ``options`` are plc_sim.rig.SimOptions fields (wheel, dof, ambient_c, seed, …); ``speed`` None
    runs lockstep flat out, otherwise at most ×speed real time. ``process`` runs the simulator in
    processes of its own (plc_sim.process; POSIX only, elsewhere it stays in-process), CAN then
    over loopback socketcand. ``realtime`` (with ``process``): the simulator keeps the pace of the
    wall clock, ×``speed`` (default ×1), and the clock given is its plc_sim.pace.PacedClock.
    """
    base = (base or WireConfig()).wires()
    options = {**SERVICE_SIM_DEFAULTS, **options}
    process = process and os.name == "posix"
    if realtime and not process:
        raise ValueError("the real-time simulator runs in processes of its own (process=True, POSIX)")
    with tempfile.TemporaryDirectory(prefix="rig-daq-sim-") as export_dir, ExitStack() as stack:
        for attempt in range(PORT_TRIES):
            wires, sim_options = _wired(base, dict(options), export_dir, process)
            try:
                rig, clock = stack.enter_context(_simulator(wires, sim_options, speed, process, realtime))
                break
            except Exception as exc:   # OSError, snap7's S7ConnectionError, a child's RuntimeError: by the words
                # a free port is free when asked, and another process may take it before ours binds it
                if not any(words in str(exc) for words in PORT_TAKEN) or attempt == PORT_TRIES - 1:
                    raise
        yield Simulator(wires, rig, clock, process)


PORT_TRIES = 3
# how a port taken meanwhile is reported: the OS's words, and pymodbus's (its server swallows the OSError)
PORT_TAKEN = ("Address already in use", "Could not start listen, please check address")


def _wired(base: WireConfig, options: dict[str, Any], export_dir: str, process: bool) -> tuple[WireConfig, SimOptions]:
    """Fresh loopback ports for the servers and CAN, and the wire sections pointed at them."""
    width, height = options["camera_size"]
    interval = options.get("camera_interval_s") or CameraConfig().interval_s
    camera = scaled_camera(dataclasses.replace(CameraConfig(), export_dir=export_dir, interval_s=interval),
                           width, height)
    if process:
        can_port = free_port()
        can = dataclasses.replace(base.can_thermocouples, interface="socketcand", channel="can0",
                                  options={"host": "127.0.0.1", "port": can_port})
        options.update(can_interface="socketcand", can_channel=str(can_port))
    else:
        channel = f"rig-daq-{uuid.uuid4().hex[:8]}"
        can = dataclasses.replace(base.can_thermocouples, interface="virtual", channel=channel, options={})
        options.update(can_channel=channel)
    wires = dataclasses.replace(
        base,
        # one reconnect attempt, 50 ms on: a drill's dropped link costs that at each read, not 0.3 s
        plc=dataclasses.replace(base.plc, host="127.0.0.1", port=free_port(), read_timeout_s=WIRE_TIMEOUT_S,
                                reconnect_attempts=1, reconnect_delay_s=0.05),
        loadcell=dataclasses.replace(base.loadcell, host="127.0.0.1", port=free_port(), timeout_s=WIRE_TIMEOUT_S),
        can_thermocouples=can,
        camera=camera,
    )
    return wires, SimOptions(**options)


@contextmanager
def _simulator(config: WireConfig, options: Any, speed: float | None, process: bool,
               realtime: bool = False) -> Iterator[tuple[Any, Clock]]:
    if process:
        from .pace import PacedClock
        from .process import ProcessSimClock, RemoteRig

        with RemoteRig(config, options, realtime=(speed or 1.0) if realtime else None) as remote:
            yield remote, PacedClock(remote.pace) if realtime else ProcessSimClock(remote, speed)
        return
    from .clock import PacedSimClock, SimClock
    from .rig import SimulatedRig

    with SimulatedRig(config, options) as rig:
        yield rig, PacedSimClock(rig, speed) if speed else SimClock(rig)

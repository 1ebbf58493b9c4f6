"""The whole simulated rig on the real wires: snap7 server, Modbus server, CAN frames, camera
exports, around the soft PLC and the plant. `advance(dt)` moves it forward in scan cycles."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from drivers.camera.regions import TyreGeometry
from drivers.config import CameraConfig, WireConfig
from drivers.pycan import can
from rig_daq.thermal import DEFAULT_AMBIENT_C

from .can_module import CanModuleSender
from .faults import RigFaults, drill, remote, remote_calls
from .flir_export import write_flir_jpeg
from .modbus_server import LoadCellServer
from .plant import Plant, constants
from .plc import PlcFaults, SoftPlc
from .sensors import THERMOCOUPLES, Thermocouples, tyre_image
from .servers import CALLS as SERVER_CALLS
from .servers import Servers
from .shared import SharedMemory
from .socketcand import SocketcandServer
from .wire_log import WireLog


@dataclass(frozen=True)
class SimOptions:
    wheel: str = "dual-steel"
    dof: int = 4
    ambient_c: float = DEFAULT_AMBIENT_C
    seed: int = 0
    scan_s: float | None = None               # default: plant.toml [scan] period_s
    camera_size: tuple[int, int] = (640, 480)  # width, height (T640)
    camera_raw_format: str = "png"            # as a T640 stores it; "raw" writes faster
    can_interface: str = "virtual"            # or "socketcand": serve CAN on TCP port can_channel
    can_channel: str = "rig"
    can_high_resolution: bool = True
    can_sim_timestamps: bool = False          # stamp frames with simulated time (a reader on the sim's clock)
    camera_interval_s: float | None = None    # default: plant.toml [sensors] camera_interval_s (spec §1: 30 s)
    wire_log: bool = False                    # log the wires' traffic on the monotonic clock (plc_sim.wire_log)
    warm: bool = False                        # the wheel starts at its plant's free-roll steady state, not at
    #                                           ambient: a limit-trip test then needs minutes of free roll, not hours
    plant: str = "lumped"                     # the wheel's thermal physics: "lumped" or "physical" (plc_sim.plant)
    nominal: bool = False                     # the physical plant's lab without drift or day-to-day variation

    def new_plant(self) -> Plant:
        return Plant(self.wheel, dof=self.dof, ambient_c=self.ambient_c, warm=self.warm, plant=self.plant,
                     seed=self.seed, nominal=self.nominal)


def scaled_camera(config: CameraConfig, width: int, height: int) -> CameraConfig:
    """The camera geometry of a 640×480 config scaled to another image size."""
    fx, fy = width / 640.0, height / 480.0

    def point(p: tuple[int, int]) -> tuple[int, int]:
        return (min(int(round(p[0] * fx)), width - 1), min(int(round(p[1] * fy)), height - 1))

    def rect(r: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
        return (int(round(r[0] * fx)), int(round(r[1] * fy)), max(1, int(round(r[2] * fx))),
                max(1, int(round(r[3] * fy))))

    return replace(config, line_l1=(point(config.line_l1[0]), point(config.line_l1[1])),
                   region_a1=rect(config.region_a1), region_a2=rect(config.region_a2))


class SimulatedRig:
    """Servers answer on ``config``'s ports and folders; the service connects as to the real rig."""

    def __init__(self, config: WireConfig, options: SimOptions | None = None,
                 memory: SharedMemory | None = None) -> None:
        """``memory``: the PLC's DBs and the load cell's force live there, served by plc_sim.servers
        in another process, instead of by servers started here."""
        self.options = options or SimOptions()
        self.config = config
        opts = self.options
        self.scan_s = opts.scan_s or constants()["scan"]["period_s"]
        self.rng = np.random.default_rng(opts.seed)
        self.plant = opts.new_plant()
        self.servers = Servers(config) if memory is None else None
        self.plc = SoftPlc(memory if self.servers is None else self.servers.s7.memory, self.plant, self.rng,
                           config.limits)
        self.loadcell: LoadCellServer | SharedMemory = memory if self.servers is None else self.servers.loadcell
        if opts.can_interface == "socketcand":   # serve CAN over loopback TCP to other processes
            self.can_bus = SocketcandServer(int(opts.can_channel))
        else:
            self.can_bus = can.Bus(interface=opts.can_interface, channel=opts.can_channel)
        self.can_sender = CanModuleSender(self.can_bus, high_resolution=opts.can_high_resolution,
                                          config=config.can_thermocouples)
        self.thermocouples = Thermocouples(self.rng)
        self.export_dir = Path(config.camera.export_dir)
        self.geometry = TyreGeometry.from_config(config.camera)
        width, height = opts.camera_size
        self.geometry.check((height, width), f"simulated {width}×{height} camera (scale the geometry of "
                                             "a 640×480 config with plc_sim.rig.scaled_camera)")
        self.faults = RigFaults()
        self.last_export: tuple[Path, float, dict[str, float]] | None = None
        self.t_s = 0.0
        self._scans = 0
        self.busy_s = 0.0   # wall time spent in advance()
        self._next_camera_s = 0.0
        self._image_number = 0
        self._next_loadcell_s = 0.0
        self.lock = threading.RLock()
        s = constants()["sensors"]
        self.camera_interval_s = opts.camera_interval_s or s["camera_interval_s"]
        self.wire = WireLog() if opts.wire_log else None
        self.camera_noise_c = s["camera_noise_c"]
        self.loadcell_noise_n = s["loadcell_noise_n"]
        self.channels = dict(config.can_thermocouples.channels)
        self._wired_thermocouples = tuple((n, c) for n, c in self.channels.items() if n in THERMOCOUPLES)

    # -- stepping ---------------------------------------------------------------------------
    def advance(self, dt_s: float) -> None:
        """Run scan cycles until ``dt_s`` more seconds have passed."""
        started = time.perf_counter()
        try:
            self._advance(dt_s)
        finally:
            self.busy_s += time.perf_counter() - started

    @property
    def next_export_s(self) -> float:
        """When the scan that writes the camera's next export ends (inf once the camera is stopped)."""
        return math.inf if self.faults.camera_stopped else self._next_camera_s

    @remote
    def scan_work(self) -> dict[str, float]:
        """Scans run so far and the wall time they took (bench/protocol.py: the simulator's share)."""
        return {"scans": self._scans, "busy_s": self.busy_s}

    def _advance(self, dt_s: float) -> None:
        with self.lock:
            end = self.t_s + dt_s
            while self.t_s < end - 1e-9:
                step = min(self.scan_s, end - self.t_s)
                self.plc.scan(step)
                self.t_s += step
                self._scans += 1
                if self.wire is not None:
                    plc = self.plc
                    self.wire.bits(self.t_s, {"alarm_overload": plc.alarm_overload,
                                              "alarm_watchdog": plc.alarm_watchdog,
                                              "alarm_drive_fault": plc.faults.drive_fault,
                                              "safe_state": plc.safe_state})
                self._send_thermocouples()
                if self.t_s >= self._next_loadcell_s - 1e-9:
                    self.loadcell.set_force_n(self.plant.axle_force_n + self.rng.standard_normal()
                                              * self.loadcell_noise_n)
                    self._next_loadcell_s += 1.0
                if self.t_s >= self._next_camera_s - 1e-9:
                    self._export_image()
                    self._next_camera_s += self.camera_interval_s

    def _send_thermocouples(self) -> None:
        readings, faults = self.thermocouples.read_c(self.plant), self.faults
        if faults.thermocouple_open or faults.thermocouple_frozen or faults.thermocouple_offset_c:
            frozen, offset = faults.thermocouple_frozen or {}, faults.thermocouple_offset_c or {}
            frames = {channel: (0.0, "open_circuit") if name in faults.thermocouple_open else
                      (frozen.get(name, readings[name]) + offset.get(name, 0.0), "ok")
                      for name, channel in self._wired_thermocouples}
        else:   # the 10 Hz path of a test without a thermocouple drill
            frames = {channel: (readings[name], "ok") for name, channel in self._wired_thermocouples}
        sent = self.can_sender.send(frames, cold_junction_c=self.plant.ambient_c,
                                    timestamp=self.t_s if self.options.can_sim_timestamps else 0.0)
        if self.wire is not None:
            self.wire.frame(self.t_s, sent)

    def camera_targets(self) -> dict[str, float]:
        return {"tyre_avg_c": self.plant.temperature("tyre"), "tyre_max_c": self.plant.max_tyre_c,
                "rim_c": self.plant.temperature("rim")}

    def _export_image(self) -> None:
        if self.faults.camera_stopped:
            return
        width, height = self.options.camera_size
        img = tyre_image((height, width), self.geometry, self.camera_targets(), self.plant.ambient_c,
                         self.rng, self.camera_noise_c)
        self._image_number += 1
        targets = self.camera_targets()
        path = write_flir_jpeg(self.export_dir / f"IR_{self._image_number:05d}.jpg", img,
                               raw_format=self.options.camera_raw_format,
                               keep_fraction=0.5 if self.faults.camera_corrupt else 1.0)
        self.last_export = (path, self.t_s, targets)
        if self.wire is not None:
            self.wire.export(self.t_s, path.name, targets)

    @remote
    def snapshot(self) -> dict[str, float | bool]:
        """The plant's and PLC's state now, as plain values (for another process)."""
        p = self.plant
        return {"t_s": self.t_s, "speed_kmh": p.speed_kmh, "axle_force_n": p.axle_force_n,
                "braking_power_w": p.braking_power_w, "driving_power_w": p.driving_power_w,
                "pressure_bar": p.pressure_bar, "shoe_c": p.temperature("shoe"), "tyre_c": p.temperature("tyre"),
                "rim_c": p.temperature("rim"), "safe_state": self.plc.safe_state,
                "alarm_watchdog": self.plc.alarm_watchdog, "images": self._image_number}

    # -- faults (plc_sim.faults: each declared here or on Servers, with its drill) ---------------
    def __getattr__(self, name: str) -> Any:
        """The servers' faults (drop_s7, loadcell_offline, …) on the in-process rig, which runs them too."""
        if name in SERVER_CALLS:
            servers = self.__dict__.get("servers")
            if servers is None:
                raise RuntimeError("the S7 and Modbus servers run in the servers' process: fault them there")
            return getattr(servers, name)
        raise AttributeError(f"{type(self).__name__} has no {name!r}")

    @drill("shoe-open", "the shoe thermocouple's wire breaks (open circuit)", "shoe", spoils=("shoe_c",))
    def open_thermocouple(self, name: str) -> None:
        self.faults.thermocouple_open = self.faults.thermocouple_open | {name}

    @drill("beam-freeze", "the beam thermocouple's reading stops changing", "beam", spoils=("beam_c",))
    def freeze_thermocouple(self, name: str) -> None:
        frozen = dict(self.faults.thermocouple_frozen or {})
        frozen[name] = self.thermocouples.read_c(self.plant)[name]
        self.faults.thermocouple_frozen = frozen

    @drill("thermocouple-jump", "the shoe reading steps by 40 °C (loose junction)", "shoe", 40.0, spoils=("shoe_c",))
    def jump_thermocouple(self, name: str, by_c: float = 40.0) -> None:
        """A loose junction: the reading steps by ``by_c`` and stays there."""
        offset = dict(self.faults.thermocouple_offset_c or {})
        offset[name] = offset.get(name, 0.0) + by_c
        self.faults.thermocouple_offset_c = offset

    @remote
    def heat_tyre(self, by_c: float) -> None:
        """A hot tyre (a dragging brake, a soft tyre): its temperature steps up by ``by_c``."""
        self.plant.heat("tyre", by_c)

    @remote
    def heat_shoe(self, by_c: float) -> None:
        """A hot shoe (a brake grabbing): the shoe thermocouple's body steps up by ``by_c``."""
        self.plant.heat("shoe", by_c)

    @remote
    def rest(self) -> None:
        """Between two tests: every fault given taken back and the rig cooled to ambient, at rest (the
        servers' faults too when they run in this process; RemoteRig.rest mends both processes)."""
        if self.servers is not None:
            self.servers.rest()
        self.faults = RigFaults()
        self.plc.faults = PlcFaults()
        opts = self.options
        self.plant = self.plc.plant = opts.new_plant()
        self.plc.restart()

    @remote
    def wire_log(self, since_mono_s: float = 0.0) -> dict[str, list]:
        """The frames, exports and alarm edges since a monotonic time (plc_sim.wire_log)."""
        if self.wire is None:
            raise RuntimeError("no wire log: start the simulator with wire_log=True (the real-time one has it)")
        return self.wire.since(since_mono_s)

    @drill("camera-stop", "the camera stops exporting")
    def stop_camera(self) -> None:
        self.faults.camera_stopped = True

    @drill("camera-corrupt", "every camera export arrives half-written")
    def corrupt_camera(self) -> None:
        """Every export from now on is cut off half-way (a camera or network share failing)."""
        self.faults.camera_corrupt = True

    @drill("load-leak", "the hydraulic cylinder leaks faster than the pump makes up: the axle load drifts off", 1.05)
    def leak_hydraulics(self, fraction_of_pump: float = 1.05) -> None:
        """The cylinder leaks faster than the pump can make up: the axle load drifts off."""
        self.plant.leak_m_per_s = fraction_of_pump * self.plant.hydraulics["max_rate_m_per_s"]

    @drill("load-spike", "a hydraulic pressure spike: the axle force jumps by 8 kN, past the rig limit", 8000.0)
    def spike_load(self, by_n: float = 8000.0) -> None:
        """A hydraulic pressure spike: the cylinder jumps out, the axle force rises by ``by_n`` at once."""
        self.plant.cylinder_m += by_n / self.plant.hydraulics["stiffness_n_per_m"]

    @drill("drive-fault", "the drive trips: alarm bit set, it coasts to a stop")
    def drive_fault(self) -> None:
        """The drive trips: it coasts to a stop and sets its alarm bit until the cause is cleared."""
        self.plc.faults.drive_fault = True

    @drill("e-stop", "someone presses the emergency stop: the PLC goes to its safe state")
    def press_estop(self) -> None:
        """Someone presses the emergency stop: the PLC goes to its safe state (no alarm bit says why)."""
        self.plc.faults.estop = True

    @drill("plc-stop", "the PLC CPU goes to STOP: outputs off, DB12 no longer updated")
    def stop_plc(self) -> None:
        """The PLC CPU goes to STOP: outputs to their substitute values, DB12 no longer updated."""
        self.plc.faults.cpu_stopped = True

    @drill("ppr-saturate", "the air supply drops: the pressure regulator cannot pass 0.5 bar", 0.5)
    def saturate_ppr(self, limit_bar: float = 0.5) -> None:
        self.plc.faults.ppr_limit_bar = limit_bar

    @drill("heartbeat-stop", "the service's heartbeat no longer reaches the PLC")
    def stop_heartbeat(self) -> None:
        """Heartbeat writes stop reaching the PLC, as if the service had died."""
        self.plc.faults.heartbeat_lost = True

    def close(self) -> None:
        if self.servers is not None:
            self.servers.close()
        self.can_bus.shutdown()

    def __enter__(self) -> SimulatedRig:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


SIM_CALLS = remote_calls(SimulatedRig)   # what the scan loop's process answers (plc_sim.scan_loop)

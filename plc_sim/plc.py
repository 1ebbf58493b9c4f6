"""The software PLC: one scan cycle reads DB10/DB11, runs the drive, load and brake loops and the
heartbeat watchdog, steps the plant and writes DB12 — the same map the real S7-1200 serves."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from drivers.config import SetpointRanges
from drivers.s7.dbmap import COMMANDS, MEASUREMENTS, PARAMETERS

from .pid import Pid
from .plant import Plant, PlantInputs, constants
from .shared import PlcMemory


@dataclass
class PlcFaults:
    """Faults the PLC side can be given (scriptable from tests)."""

    ppr_limit_bar: float | None = None     # regulator cannot exceed this (supply lost): saturates
    heartbeat_lost: bool = False           # heartbeat writes no longer reach the PLC
    drive_fault: bool = False              # the drive has tripped: it coasts down, alarm bit set
    cpu_stopped: bool = False              # CPU in STOP: outputs at substitute values, no DB12 updates
    estop: bool = False                    # the emergency-stop circuit is open: safe state, no alarm word


OVERLOAD_FACTOR = 1.1   # the PLC's own axle-overload trip: this far above the rig's axle-force limit


def overload_n(limits: SetpointRanges) -> float:
    """The axle force at which the PLC sets its overload alarm and goes to its safe state."""
    return limits.axle_force_n.high * OVERLOAD_FACTOR


class SoftPlc:
    def __init__(self, memory: PlcMemory, plant: Plant, rng: np.random.Generator,
                 limits: SetpointRanges | None = None) -> None:
        self.memory = memory
        self.plant = plant
        self.rng = rng
        self.limits = limits or SetpointRanges()
        self.faults = PlcFaults()
        c = constants()
        self.noise = c["sensors"]
        memory.write(PARAMETERS, c["plc_defaults"])
        self.t_s = 0.0
        self.scan_count = 0
        self.brake_pid = Pid(0.0, 0.0)
        self.load_pid = Pid(0.0, 0.0, out_min=-100.0, out_max=100.0)
        self._commands_raw = b""
        self._parameters_raw = b""
        self.commands: dict = {}
        self.parameters: dict = {}
        # simulated seconds per second of the service's clock: run alone at ×N (python -m plc_sim --speed N)
        # beside a service on real time, the watchdog counts the service's seconds, as a PLC beside a rig does
        self.watchdog_scale = 1.0
        self.watchdog_clock: Callable[[], float] | None = None   # real seconds instead (the real-time simulator)
        self._last_heartbeat: int | None = None
        self._heartbeat_at = 0.0
        self._reset_was = False
        self.safe_state = False
        self.alarm_watchdog = False
        self.alarm_overload = False
        self._brake_enabled = False
        self.inputs = PlantInputs()
        self._image = bytearray(MEASUREMENTS.size)
        # DB12 images of scans after this time are held back, the latest one published once allowed
        # (the simulator in its own process runs a little ahead, yet a read at the service's whole
        # seconds sees exactly that second's measurements)
        self.publish_until_s = math.inf
        self._held = False

    def restart(self) -> None:
        """A restart of the CPU between tests: DB10 at its start values (every command off), no
        alarm latched, the controllers at rest; DB11's parameters stay as the service wrote them."""
        with self.memory.locked(COMMANDS) as area:
            area[:] = bytes(len(area))
        self._commands_raw = b""
        self.safe_state = self.alarm_watchdog = self.alarm_overload = self._brake_enabled = False
        self._last_heartbeat, self._reset_was = None, False
        self._heartbeat_at = self.t_s if self.watchdog_clock is None else self.watchdog_clock()
        self.brake_pid.reset(0.0)
        self.load_pid.reset(0.0)
        self.inputs = PlantInputs()

    def _read_blocks(self) -> None:
        areas = self.memory.areas
        with self.memory.lock.held():   # a client's write may be under way (from another process, too)
            raw, raw_parameters = bytes(areas[COMMANDS.number]), bytes(areas[PARAMETERS.number])
        if raw != self._commands_raw:
            self._commands_raw, self.commands = raw, COMMANDS.decode(raw)
        raw = raw_parameters
        if raw != self._parameters_raw:
            self._parameters_raw, p = raw, PARAMETERS.decode(raw)
            self.parameters = p
            self.brake_pid.kp, self.brake_pid.ki, self.brake_pid.kd = p["brake_kp"], p["brake_ki"], p["brake_kd"]
            self.load_pid.kp, self.load_pid.ki, self.load_pid.kd = p["load_kp"], p["load_ki"], p["load_kd"]

    def _watchdog(self) -> None:
        cmd, beat = self.commands, self.commands["heartbeat"]
        now = self.t_s if self.watchdog_clock is None else self.watchdog_clock()
        if not self.faults.heartbeat_lost and beat != self._last_heartbeat:
            self._last_heartbeat, self._heartbeat_at = beat, now
        active = cmd["drive_on"] or cmd["load_on"] or cmd["brake_loop_on"]
        timeout = self.parameters["watchdog_timeout_s"] * (self.watchdog_scale if self.watchdog_clock is None else 1.0)
        if active and timeout > 0 and now - self._heartbeat_at > timeout and not self.safe_state:
            self.safe_state = self.alarm_watchdog = True
        if cmd["reset"] and not self._reset_was and now - self._heartbeat_at <= timeout:
            self.safe_state = self.alarm_watchdog = self.alarm_overload = False  # acknowledged, heartbeat alive
        self._reset_was = cmd["reset"]

    def _stopped_scan(self, dt_s: float) -> None:
        """CPU in STOP: the program does not run; outputs go to their substitute values (0: regulator
        vented, valves closed) and the drive, without its PROFINET controller, coasts down."""
        inputs = self.inputs
        inputs.drive_on, inputs.ppr_command_bar, inputs.dcv_state, inputs.pcv_pct = False, 0.0, 0, 0.0
        self.plant.step(dt_s, inputs)
        self.t_s += dt_s

    def scan(self, dt_s: float) -> None:
        if self.faults.cpu_stopped:
            self._stopped_scan(dt_s)
            return
        self._read_blocks()
        self._watchdog()
        if self.faults.estop:
            self.safe_state = True
        cmd, par, plant, noise = self.commands, self.parameters, self.plant, self.rng.standard_normal(5).tolist()
        measured_force = plant.axle_force_n + noise[0] * self.noise["loadcell_noise_n"]
        measured_power = plant.driving_power_w + noise[1] * self.noise["power_noise_w"] if plant.drive_running else 0.0
        if measured_force > overload_n(self.limits):
            self.alarm_overload = self.safe_state = True
        inputs = self.inputs
        inputs.drive_on = bool(cmd["drive_on"]) and not self.faults.drive_fault
        inputs.speed_setpoint_kmh = max(0.0, min(cmd["speed_setpoint_kmh"], self.limits.speed_kmh.high))
        inputs.ramp_kmh_per_s = par["speed_ramp_kmh_per_s"] if par["speed_ramp_kmh_per_s"] > 0 else 1.0
        # axle load: DCV direction and PCV rate from the force PID; unload in the safe state
        if cmd["load_on"] and not self.safe_state:
            error = cmd["force_setpoint_n"] - measured_force
            if abs(error) <= par["force_deadband_n"]:
                inputs.dcv_state, inputs.pcv_pct = 0, 0.0
            else:
                u = self.load_pid.update(error, dt_s)
                inputs.dcv_state, inputs.pcv_pct = (1 if u > 0 else -1), abs(u)
        else:
            self.load_pid.reset(0.0)
            inputs.dcv_state, inputs.pcv_pct = (-1, 100.0) if plant.cylinder_m > 0 else (0, 0.0)
        # braking pressure: PID on driving power, only while the drive turns and nothing tripped
        enabled = cmd["brake_loop_on"] and plant.drive_running and not self.safe_state
        high = par["ppr_max_bar"] if self.faults.ppr_limit_bar is None else min(par["ppr_max_bar"],
                                                                                 self.faults.ppr_limit_bar)
        self.brake_pid.out_min, self.brake_pid.out_max = par["ppr_min_bar"], high
        if enabled:
            error = cmd["power_setpoint_w"] - measured_power
            if not self._brake_enabled:
                self.brake_pid.reset(inputs.ppr_command_bar, error)  # bumpless
            inputs.ppr_command_bar = self.brake_pid.update(error, dt_s)
        else:
            inputs.ppr_command_bar = 0.0
            self.brake_pid.saturated = False
        self._brake_enabled = enabled
        plant.step(dt_s, inputs)
        self.t_s += dt_s
        self.scan_count += 1
        self._write_measurements(measured_force, measured_power, noise)

    def _write_measurements(self, force_n: float, power_w: float, noise: list[float]) -> None:
        plant, inputs, n = self.plant, self.inputs, self.noise
        running = abs(plant.speed_kmh - inputs.speed_setpoint_kmh) <= constants()["drive"]["running_band_kmh"]
        values = {
            "speed_kmh": max(plant.speed_kmh + noise[2] * n["speed_noise_kmh"], 0.0) if plant.drive_running else 0.0,
            "driving_power_w": power_w,
            "motor_torque_nm": plant.motor_torque_nm,
            "braking_pressure_bar": max(plant.pressure_bar + noise[3] * n["pressure_noise_bar"], 0.0),
            "axle_force_n": force_n,
            "ppr_command_bar": inputs.ppr_command_bar,
            "pcv_command_pct": inputs.pcv_pct,
            "dcv_state": inputs.dcv_state,
            "drive_running": bool(inputs.drive_on and running and plant.drive_running),
            "load_active": bool(self.commands["load_on"] and not self.safe_state),
            "brake_loop_active": self._brake_enabled,
            "safe_state": self.safe_state,
            "alarm_watchdog": self.alarm_watchdog,
            "alarm_ppr_saturated": self.brake_pid.saturated,
            "alarm_overload": self.alarm_overload,
            "alarm_drive_fault": self.faults.drive_fault,
            "heartbeat_echo": self._last_heartbeat or 0,
            "scan_count": self.scan_count % 2**32,
        }
        MEASUREMENTS.encode(values, self._image)
        self._held = True
        self.publish(self.publish_until_s)

    def publish(self, until_s: float) -> None:
        """Let DB12 show scans up to ``until_s``; publishes the held image if its scan is due."""
        self.publish_until_s = until_s
        if self._held and self.t_s <= until_s + 1e-9:
            with self.memory.locked(MEASUREMENTS) as area:
                area[:] = self._image
            self._held = False

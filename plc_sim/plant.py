"""The rig's physics: drive and rollers, brake booster and friction, hydraulic cylinder, and the
wheel's temperatures: the lumped model (rig_daq.thermal) stepped exactly, or the physical plant.

Inputs per step come from the PLC (drive command, PPR pressure, DCV/PCV); outputs are the true
values that the sensors then measure.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass
from functools import cache
from importlib import resources
from statistics import fmean
from typing import Any

import numpy as np

from rig_daq.thermal import DEFAULT_AMBIENT_C, max_tyre_model, profiles, wheel_model, wheel_spec
from rig_daq.thermal.max_tyre import MaxTyreModel
from rig_daq.thermal.parameters import derivation, tested_wheels

from .physical import PhysicalThermal

HOUR = 3600.0


@cache
def constants() -> dict[str, Any]:
    return tomllib.loads(resources.files("plc_sim").joinpath("data/plant.toml").read_text())


def check_ambient(ambient_c: float) -> None:
    """ValueError unless ``ambient_c`` is a lab's air ([lab] of plant.toml)."""
    lab = constants()["lab"]
    if not lab["ambient_min_c"] <= ambient_c <= lab["ambient_max_c"]:   # NaN fails both
        raise ValueError(f"ambient {ambient_c:g} °C: the simulated lab's air must be within "
                         f"{lab['ambient_min_c']:g}…{lab['ambient_max_c']:g} °C")


def check_seed(seed: int) -> None:
    """ValueError unless ``seed`` can seed the noise and the lab: numpy's generators take no negative
    seed, and below 2**63 it stays a 64-bit integer wherever run.json's simulator key is read."""
    if not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise ValueError(f"seed {seed!r}: the simulator's seed is a whole number from 0 to {2**63 - 1}")


def reference_wheels(wheel: str) -> list[str]:
    return [wheel] if wheel in tested_wheels() else list(derivation(wheel)["references"])


def tyre_radius_m(tyre_size: str) -> float:
    """Unloaded radius from an ETRTO size such as 315/80 R22.5."""
    match = re.fullmatch(r"\s*(\d+)/(\d+)\s*R\s*(\d+(?:\.\d+)?)\s*", tyre_size)
    if not match:
        raise ValueError(f"not an ETRTO tyre size: {tyre_size!r}")
    width_mm, aspect, rim_in = float(match[1]), float(match[2]), float(match[3])
    return (rim_in * 25.4 / 2 + width_mm * aspect / 100) / 1000


def wheel_radius_m(wheel: str) -> float:
    return fmean(tyre_radius_m(wheel_spec(w).tyre_size) for w in reference_wheels(wheel))


def driveline_slope_w_per_c(wheel: str) -> float:
    """How fast the driveline losses fall as the tyre warms (W/°C), from the drift of spec §2.

    The measured braking power under constant driving power rose from ``start`` to ``at_4h``; the
    model under that linear drift gives the tyre's rise over the same 4 h; their ratio is the
    slope. Derived wheels take the mean of their references.
    """
    slopes = []
    for name in reference_wheels(wheel):
        drift = wheel_spec(name).braking_power_w
        m = wheel_model(name)
        t = np.arange(0.0, 4 * HOUR + 1, 30.0)
        # the array, not the DataFrame: the scan loop's process imports no pandas (~0.5 s a simulator)
        tyre = m.simulate_array(t, profiles.linear_drift(t, drift["start"], drift["at_4h"]))[:, m.states.index("tyre")]
        slopes.append((drift["at_4h"] - drift["start"]) / (tyre[-1] - tyre[0]))
    return fmean(slopes)


def max_tyre_for(wheel: str) -> MaxTyreModel:
    """spec §5 fit; derived wheels have none, so they use their references' mean (a stand-in)."""
    if wheel in tested_wheels():
        return max_tyre_model(wheel)
    fits = [max_tyre_model(w) for w in reference_wheels(wheel)]
    return MaxTyreModel(fmean(f.tau1_s for f in fits), fmean(f.tau2_s for f in fits), fmean(f.K_w_per_c for f in fits))


@dataclass
class PlantInputs:
    drive_on: bool = False
    speed_setpoint_kmh: float = 0.0
    ramp_kmh_per_s: float = 1.0
    ppr_command_bar: float = 0.0
    dcv_state: int = 0
    pcv_pct: float = 0.0


PLANTS = ("lumped", "physical")


class LumpedThermal:
    """The wheel as rig_daq.thermal's lumped model, stepped exactly; the maximum tyre (A1) from spec §5."""

    kind = "lumped"

    def __init__(self, wheel: str, dof: int, ambient_c: float, warm: bool) -> None:
        self.model = wheel_model(wheel, dof=dof)
        self.ambient_c = ambient_c
        self.temperatures_c = self.model.steady_temperatures(0.0, ambient_c) if warm else \
            np.full(len(self.model.states), float(ambient_c))
        self._index = {s: i for i, s in enumerate(self.model.states)}
        self._friction_body = self._index["virtual" if dof == 5 else "shoe"]
        self.free_roll_tyre_c = self.model.steady_state(0.0, ambient_c)["temperature_c"]["tyre"]
        p = self.model.parameters
        self.wheel_heat_w = p.Q_hysteresis + p.Q_friction
        self.max_tyre = max_tyre_for(wheel)
        self._max_tyre_state = np.zeros(2)
        self._max_tyre_base_c: float | None = None

    def temperature(self, body: str) -> float:
        return float(self.temperatures_c[self._index[body]])

    @property
    def friction_surface_c(self) -> float:
        return float(self.temperatures_c[self._friction_body])

    def heat(self, body: str, by_c: float) -> None:
        self.temperatures_c[self._index[body]] += by_c

    @property
    def max_tyre_c(self) -> float:
        """Region A1: the tyre average until the brakes first act, then base + spec §5 rise."""
        if self._max_tyre_base_c is None:
            return self.temperature("tyre")
        return self._max_tyre_base_c + float(self._max_tyre_state[1])

    def step(self, dt_s: float, braking_power_w: float, load_speed_ratio: float) -> None:
        p = self.model.parameters
        self.temperatures_c = self.model.step(
            self.temperatures_c, dt_s, braking_power_w, self.ambient_c,
            heat_w={"tyre": p.Q_hysteresis * load_speed_ratio, "beam": p.Q_friction * load_speed_ratio})
        self._step_max_tyre(dt_s, braking_power_w)

    def _step_max_tyre(self, dt_s: float, braking_power_w: float) -> None:
        if self._max_tyre_base_c is None:
            if braking_power_w <= 0.0:
                return
            self._max_tyre_base_c = self.temperature("tyre")
        m = self.max_tyre
        # the two cascaded lags of spec §5, exact for the held input (x1 → x2, both from rest)
        a1, a2 = math.exp(-dt_s / m.tau1_s), math.exp(-dt_s / m.tau2_s)
        x1, x2 = self._max_tyre_state
        u = braking_power_w / m.K_w_per_c
        x1_new = u + (x1 - u) * a1
        if abs(m.tau1_s - m.tau2_s) < 1e-9 * m.tau1_s:
            x2_new = u + (x2 - u) * a2 + (x1 - u) * (dt_s / m.tau2_s) * a2
        else:
            x2_new = u + (x2 - u) * a2 + (x1 - u) * m.tau1_s / (m.tau1_s - m.tau2_s) * (a1 - a2)
        self._max_tyre_state[:] = (x1_new, x2_new)


def thermal_plant(plant: str, wheel: str, dof: int = 4, ambient_c: float = DEFAULT_AMBIENT_C, warm: bool = False,
                  seed: int = 0, nominal: bool = False) -> LumpedThermal | PhysicalThermal:
    """The wheel's temperatures by name: ``lumped`` (rig_daq.thermal's model, exact) or ``physical``."""
    if plant == "lumped":
        return LumpedThermal(wheel, dof, ambient_c, warm)
    if plant == "physical":
        if dof != 4:
            raise ValueError("--dof chooses the lumped plant's model; the physical plant has bodies of its own")
        return PhysicalThermal(wheel, ambient_c, warm, seed, nominal)
    raise ValueError(f"unknown plant {plant!r}; choose from {', '.join(PLANTS)}")


class Plant:
    """True state of the rig; `step(dt, inputs)` advances it."""

    def __init__(self, wheel: str = "dual-steel", dof: int = 4, ambient_c: float = DEFAULT_AMBIENT_C,
                 warm: bool = False, plant: str = "lumped", seed: int = 0, nominal: bool = False) -> None:
        """``warm``: start at the free-roll steady state (else cold, at ambient). ``plant``: the wheel's
        thermal physics (thermal_plant); ``seed`` and ``nominal`` the physical plant's lab (plc_sim.lab)."""
        c = constants()
        check_ambient(ambient_c)
        self.wheel = wheel
        self.thermal = thermal_plant(plant, wheel, dof, ambient_c, warm, seed, nominal)
        self.wheel_radius_m = wheel_radius_m(wheel)
        self.rated_force_n = c["rated"]["axle_force_n"]
        self.rated_speed_kmh = c["rated"]["speed_kmh"]
        self.brake = c["brake"]
        self.hydraulics = c["hydraulics"]
        drive = c["drive"]
        self.motor_rad_per_m = drive["motor_turns_per_roller_turn"] / drive["roller_radius_m"]
        self.running_band_kmh = drive["running_band_kmh"]
        # Driveline losses: the configured value at the free-roll steady state, falling as the tyre warms.
        self.driveline_slope = driveline_slope_w_per_c(wheel)
        self.driveline_at_free_roll_w = c["driveline"]["loss_at_free_roll_w"]
        self.thermal_step_s = c["scan"]["thermal_step_s"]
        self._held = [0.0, 0.0, 0.0]  # seconds, braking energy (J), load·speed ratio × seconds
        # true values
        self.speed_kmh = 0.0
        self.pressure_bar = 0.0
        self.cylinder_m = 0.0
        self.braking_power_w = 0.0
        self.driving_power_w = 0.0
        self.motor_torque_nm = 0.0
        self.brake_override_w: float | None = None
        self.leak_m_per_s = 0.0           # fault: the cylinder loses this much travel a second

    @property
    def ambient_c(self) -> float:
        return self.thermal.ambient_c

    @property
    def temperatures_c(self) -> np.ndarray:
        """The lumped plant's state vector (rig_daq.thermal's order)."""
        return self.thermal.temperatures_c

    # -- derived quantities ---------------------------------------------------------------
    @property
    def axle_force_n(self) -> float:
        return self.hydraulics["stiffness_n_per_m"] * self.cylinder_m

    @property
    def load_speed_ratio(self) -> float:
        """Axle force × speed over the rated point: scales hysteresis and bearing heat."""
        return (self.axle_force_n / self.rated_force_n) * (self.speed_kmh / self.rated_speed_kmh)

    def friction_ratio(self) -> float:
        b = self.brake
        over = self.thermal.friction_surface_c - b["fade_start_c"]
        return max(b["fade_floor"], 1.0 - b["fade_per_c"] * over) if over > 0 else 1.0

    def free_roll_power_w(self) -> float:
        wheel_heat = self.thermal.wheel_heat_w * self.load_speed_ratio
        tyre = self.thermal.temperature("tyre")
        driveline = self.driveline_at_free_roll_w + self.driveline_slope * (self.thermal.free_roll_tyre_c - tyre)
        return wheel_heat + max(driveline, 0.0) * self.speed_kmh / self.rated_speed_kmh

    def temperature(self, body: str) -> float:
        return self.thermal.temperature(body)

    def heat(self, body: str, by_c: float) -> None:
        """Raise one body's temperature at once (a fault drill: a hot tyre)."""
        self.thermal.heat(body, by_c)

    @property
    def max_tyre_c(self) -> float:
        """Region A1, as the camera sees it."""
        return self.thermal.max_tyre_c

    # -- time step -------------------------------------------------------------------------
    def step(self, dt_s: float, inputs: PlantInputs) -> None:
        b = self.brake
        # drive: ramp towards the setpoint (or to a stop)
        target = inputs.speed_setpoint_kmh if inputs.drive_on else 0.0
        change = inputs.ramp_kmh_per_s * dt_s
        self.speed_kmh += max(-change, min(change, target - self.speed_kmh))
        # hydraulics: DCV direction, PCV rate
        rate = inputs.dcv_state * max(0.0, min(inputs.pcv_pct, 100.0)) / 100.0 * self.hydraulics["max_rate_m_per_s"]
        self.cylinder_m = max(0.0, self.cylinder_m + (rate - self.leak_m_per_s) * dt_s)
        # brake booster: first-order lag to the regulator command
        alpha = 1.0 - math.exp(-dt_s / b["pressure_time_constant_s"])
        self.pressure_bar += (max(inputs.ppr_command_bar, 0.0) - self.pressure_bar) * alpha
        wheel_rad_s = self.speed_kmh / 3.6 / self.wheel_radius_m
        torque = b["torque_nm_per_bar"] * max(self.pressure_bar - b["threshold_bar"], 0.0) * self.friction_ratio()
        braking = torque * wheel_rad_s if self.brake_override_w is None else self.brake_override_w
        self.braking_power_w = braking if self.speed_kmh > 0 else 0.0
        # heat: braking into the friction body, hysteresis and bearings scaled by load × speed;
        # the thermal model (time constants of 10 min and more) steps on the interval's mean inputs
        held = self._held
        held[0] += dt_s
        held[1] += self.braking_power_w * dt_s
        held[2] += self.load_speed_ratio * dt_s
        if held[0] >= self.thermal_step_s - 1e-9:
            self.thermal.step(held[0], held[1] / held[0], held[2] / held[0])
            held[:] = (0.0, 0.0, 0.0)
        # drive holds the speed: it supplies the free-roll losses plus the braking power
        self.driving_power_w = self.free_roll_power_w() + self.braking_power_w if self.speed_kmh > 0 else 0.0
        motor_rad_s = self.speed_kmh / 3.6 * self.motor_rad_per_m
        self.motor_torque_nm = self.driving_power_w / motor_rad_s if motor_rad_s > 0 else 0.0

    @property
    def drive_running(self) -> bool:
        return self.speed_kmh > 0.0

"""The physical plant: the wheel with what the lumped model of spec §4 leaves out (docs/physical-plant.md).

Six bodies: axle beam, brake shoe, drum (the friction surface), rim, tyre bead and tyre tread.
Friction heat enters the drum; the shoe thermocouple on the shoe's inner face sees it through the
lining. The drum radiates, εσA(T⁴ − T∞⁴), beside its convection; every body's convection follows
the air's properties at its film temperature. The lab's air drifts over the test and each test's
paths differ a little from the last (plc_sim.lab). It does not step rig_daq.thermal's model: the
published parameters only place its air paths, so that at the 2.5 kW operating point every flow is
the published model's (`physical_parameters`).

Stepped with classical Runge–Kutta, the heat in and the heat lost integrated with the temperatures,
so that heat in = stored + lost to rounding over any test.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, replace
from functools import cache
from importlib import resources
from statistics import fmean
from typing import Any

from rig_daq.thermal import ThermalParameters, wheel_model, wheel_parameters
from rig_daq.thermal.cfrp import BRAKE_MATERIAL, TYRE_MATERIAL, contact_conductivity
from rig_daq.thermal.max_tyre import MaxTyreModel
from rig_daq.thermal.parameters import derivation, five_dof_defaults, material, tested_wheels, wheel_spec

from .air import STEFAN_BOLTZMANN, ZERO_C_K, film_factor
from .lab import Lab

BODIES = ("beam", "shoe", "drum", "rim", "bead", "tread")
LINKS = (("shoe", "beam"), ("drum", "shoe"), ("drum", "rim"), ("rim", "bead"), ("bead", "tread"))
MAX_SUBSTEP_S = 30.0


@cache
def data() -> dict[str, Any]:
    return tomllib.loads(resources.files("plc_sim").joinpath("data/physical.toml").read_text())


class CalibrationError(ValueError):
    """The physical data cannot carry the published flows of a wheel (a path would be negative)."""


@dataclass(frozen=True)
class PhysicalParameters:
    """One wheel's physical plant: capacities J/°C, conduction W/°C, convection W/°C at each body's
    film temperature ``film_c`` (they scale with the air there), the drum's εA (m²), heat at the rated
    load and speed (W) and the operating point it was placed at."""

    capacity_j_per_c: dict[str, float]
    conduction_w_per_c: dict[tuple[str, str], float]
    convection_w_per_c: dict[str, float]
    film_c: dict[str, float]
    radiation_m2: float
    friction_w: float
    hysteresis_w: dict[str, float]
    operating_c: dict[str, float]
    ambient_c: float

    @property
    def drum_area_m2(self) -> float:
        b = data()["brake"]
        return math.pi * b["drum_outer_diameter_m"] * b["drum_width_m"]

    @property
    def drum_emissivity(self) -> float:
        """The emissivity εA implies over the drum's outer area (oxidised steel and cast iron: 0.6–0.95)."""
        return self.radiation_m2 / self.drum_area_m2

    def varied(self, factors: dict[str, float]) -> PhysicalParameters:
        """The day's test: air paths, contacts and hysteresis times the lab's factors (plc_sim.lab)."""
        return replace(
            self,
            convection_w_per_c={b: u * factors[f"air:{b}"] for b, u in self.convection_w_per_c.items()},
            conduction_w_per_c={k: u * factors[f"contact:{k[0]}-{k[1]}"] for k, u in self.conduction_w_per_c.items()},
            hysteresis_w={b: q * factors["hysteresis"] for b, q in self.hysteresis_w.items()})


@cache
def physical_parameters(wheel: str) -> PhysicalParameters:
    """The physical plant of ``wheel``: placed on the published model at the operating point (a
    tested wheel) or built from its references with its own rim (a derived one), then calibrated."""
    return calibrated(wheel, placed(wheel) if wheel in tested_wheels() else derived(wheel))


def placed(wheel: str) -> PhysicalParameters:
    """A tested wheel's physical plant whose steady state at [operating_point] is the published one.

    The lumped model's steady state there (beam, shoe, rim, tyre average) and spec §5's maximum tyre
    (the bead) are the physical plant's too: the drum is hotter than the shoe by what the lining
    needs to carry the shoe's flow to the beam; the drum→rim and rim→bead contacts carry the
    published shoe→rim and rim→tyre flows; the drum loses the published U_sa's flow, half of it
    radiated; the bead→tread path and the tyre's convection balance bead and tread.
    """
    d = data()
    op, brake, tyre = d["operating_point"], d["brake"], d["tyre"]
    power, t_air = op["braking_power_w"], op["ambient_c"]
    p = wheel_parameters(wheel)
    model = wheel_model(wheel)
    steady = model.steady_state(power, t_air)["temperature_c"]
    t_b, t_s, t_r, t_t = (steady[k] for k in ("beam", "shoe", "rim", "tyre"))
    t_e = model.steady_state(0.0, t_air)["temperature_c"]["tyre"] + power / _max_tyre(wheel).K_w_per_c
    f, a, phi = tyre["bead_mass_fraction"], tyre["bead_air_share"], tyre["bead_hysteresis_share"]
    t_tr = (t_t - f * t_e) / (1 - f)
    u_ds = lining_w_per_c()
    t_d = t_s + p.U_sb * (t_s - t_b) / u_ds
    u_dr = p.U_sr * (t_s - t_r) / (t_d - t_r)
    u_rb = p.U_rt * (t_r - t_t) / (t_r - t_e)
    drum_loss = p.U_sa * (t_s - t_air)
    share = brake["radiation_share"]
    radiation_m2 = share * drum_loss / (STEFAN_BOLTZMANN * ((t_d + ZERO_C_K) ** 4 - (t_air + ZERO_C_K) ** 4))
    # bead and tread: into the tyre from the rim and hysteresis, out by convection split a : 1 − a per °C
    g = (p.U_rt * (t_r - t_t) + p.Q_hysteresis) / (a * (t_e - t_air) + (1 - a) * (t_tr - t_air))
    u_bt = ((1 - a) * g * (t_tr - t_air) - (1 - phi) * p.Q_hysteresis) / (t_e - t_tr)
    paths = {"drum→rim": u_dr, "rim→bead": u_rb, "bead→tread": u_bt, "tyre to air": g}
    if min(paths.values()) <= 0 or not t_r > t_e > t_tr:
        raise CalibrationError(f"{wheel}: the physical data cannot carry the published flows "
                               f"({', '.join(f'{k} {v:.3g} W/°C' for k, v in paths.items())})")
    operating = {"beam": t_b, "shoe": t_s, "drum": t_d, "rim": t_r, "bead": t_e, "tread": t_tr}
    convection = {"beam": p.U_ba, "drum": (1 - share) * drum_loss / (t_d - t_air), "rim": p.U_ra,
                  "bead": a * g, "tread": (1 - a) * g}
    return PhysicalParameters(
        capacity_j_per_c=_capacities(p), conduction_w_per_c={
            ("shoe", "beam"): p.U_sb, ("drum", "shoe"): u_ds, ("drum", "rim"): u_dr, ("rim", "bead"): u_rb,
            ("bead", "tread"): u_bt},
        convection_w_per_c=convection, film_c={b: (operating[b] + t_air) / 2 for b in convection},
        radiation_m2=radiation_m2, friction_w=p.Q_friction,
        hysteresis_w={"bead": phi * p.Q_hysteresis, "tread": (1 - phi) * p.Q_hysteresis},
        operating_c=operating, ambient_c=t_air)


def derived(wheel: str) -> PhysicalParameters:
    """A derived wheel (spec §4.3) as its references with its own rim: the contacts at the rim scaled
    by k̄ of the materials that meet there, the rest the references' mean."""
    how = derivation(wheel)
    refs = [placed(w) for w in how["references"]]
    rim = material(how["rim_material"])

    def contact(ref_wheel: str, other: str) -> float:
        return contact_conductivity(material(other), rim) / \
            contact_conductivity(material(other), wheel_spec(ref_wheel).rim_material)

    def mean(get: Any) -> float:
        return fmean(get(r) for r in refs)

    scaled = {("drum", "rim"): BRAKE_MATERIAL, ("rim", "bead"): TYRE_MATERIAL}
    conduction = {}
    for key in refs[0].conduction_w_per_c:
        conduction[key] = fmean(r.conduction_w_per_c[key] * (contact(w, scaled[key]) if key in scaled else 1.0)
                                for w, r in zip(how["references"], refs, strict=True))
    p = wheel_parameters(wheel)
    return PhysicalParameters(
        capacity_j_per_c=_capacities(p), conduction_w_per_c=conduction,
        convection_w_per_c={b: mean(lambda r, b=b: r.convection_w_per_c[b]) for b in refs[0].convection_w_per_c},
        film_c={b: mean(lambda r, b=b: r.film_c[b]) for b in refs[0].film_c},
        radiation_m2=mean(lambda r: r.radiation_m2), friction_w=p.Q_friction,
        hysteresis_w={b: mean(lambda r, b=b: r.hysteresis_w[b]) for b in refs[0].hysteresis_w},
        operating_c={}, ambient_c=refs[0].ambient_c)


def calibrated(wheel: str, start: PhysicalParameters) -> PhysicalParameters:
    """``start`` with its paths to air scaled (beam, drum, rim, tyre) so that the protocol at the
    operating point ends its braking where the published model does, body by body (beam, shoe,
    rim, tyre average): the published parameters were fitted to the rig's 4 h curves."""
    import numpy as np

    target = np.array(_lumped_end(wheel))
    knobs = (("beam",), ("drum",), ("rim",), ("bead", "tread"))

    def scaled(log_scale: np.ndarray) -> PhysicalParameters:
        factors = {b: float(np.exp(x)) for bodies, x in zip(knobs, log_scale, strict=True) for b in bodies}
        return replace(start, convection_w_per_c={b: u * factors[b] for b, u in start.convection_w_per_c.items()},
                       radiation_m2=start.radiation_m2 * factors["drum"])

    def error(log_scale: np.ndarray) -> np.ndarray:
        return np.log(np.array(protocol_end(scaled(log_scale))) - start.ambient_c) - np.log(target - start.ambient_c)

    x = np.zeros(len(knobs))
    e = error(x)
    jac = np.empty((len(e), len(x)))
    for k in range(len(x)):
        dx = x.copy()
        dx[k] += 0.02
        jac[:, k] = (error(dx) - e) / 0.02
    for _ in range(20):   # the chord method: Newton's steps on the first Jacobian
        if np.max(np.abs(e)) < 1e-4:
            break
        x -= np.linalg.solve(jac, e)
        e = error(x)
    else:
        raise CalibrationError(f"{wheel}: the physical plant's calibration did not converge ({np.max(np.abs(e)):.2g})")
    out = scaled(x)
    return replace(out, operating_c=dict(zip(BODIES, Network(out).steady(
        data()["operating_point"]["braking_power_w"], 1.0, out.ambient_c), strict=True)))


def _protocol() -> tuple[float, float, float]:
    """The protocol the calibration runs: free roll and braking (s), power (W)."""
    op = data()["operating_point"]
    return op["free_roll_h"] * 3600, op["braking_h"] * 3600, op["braking_power_w"]


def _lumped_end(wheel: str) -> list[float]:
    free_roll_s, braking_s, power = _protocol()
    ambient = data()["operating_point"]["ambient_c"]
    t = [0.0, free_roll_s, free_roll_s + braking_s]
    model = wheel_model(wheel)
    states = model.states
    end = model.simulate_array(t, [0.0, power, power], initial_c=[ambient] * len(states), ambient_c=ambient)[-1]
    return [float(end[states.index(b)]) for b in ("beam", "shoe", "rim", "tyre")]


def protocol_end(pp: PhysicalParameters, step_s: float = 60.0) -> list[float]:
    """beam, shoe, rim and tyre average of the nominal plant ``pp`` at the end of the protocol's
    braking, from ambient, at the rated load and the operating power held."""
    free_roll_s, braking_s, power = _protocol()
    net = Network(pp)
    T = [pp.ambient_c] * len(BODIES)
    t = 0.0
    while t < free_roll_s + braking_s - 1e-6:
        T, _ = net.step(T, step_s, power if t >= free_roll_s - 1e-6 else 0.0, 1.0, pp.ambient_c)
        t += step_s
    f = data()["tyre"]["bead_mass_fraction"]
    ix = BODIES.index
    return [T[ix("beam")], T[ix("shoe")], T[ix("rim")], f * T[ix("bead")] + (1 - f) * T[ix("tread")]]


def lining_w_per_c() -> float:
    b = data()["brake"]
    return b["lining_k_w_per_m_c"] * b["lining_area_m2"] / b["lining_thickness_m"]


def _capacities(p: ThermalParameters) -> dict[str, float]:
    f = data()["tyre"]["bead_mass_fraction"]
    shoe = _shoe_capacity()
    return {"beam": p.C_b, "shoe": shoe, "drum": p.C_s - shoe, "rim": p.C_r, "bead": f * p.C_t,
            "tread": (1 - f) * p.C_t}


def _shoe_capacity() -> float:
    """spec §4's five-body fit: the shoe alone (the rest of the four-body 'shoe' is the drum)."""
    return five_dof_defaults()["C_s"]


def _max_tyre(wheel: str) -> MaxTyreModel:
    from .plant import max_tyre_for  # plant imports this module

    return max_tyre_for(wheel)


class _FilmTable:
    """film_factor on a 0.5 °C grid, read by linear interpolation: a step of the plant reads it 24
    times, and the properties' own formulas cost 20× more."""

    LOW_C, STEP_C, N = -60.0, 0.5, 1500

    def __init__(self) -> None:
        self.values = [film_factor(self.LOW_C + i * self.STEP_C) for i in range(self.N + 1)]

    def __call__(self, t_c: float) -> float:
        x = (t_c - self.LOW_C) / self.STEP_C
        i = min(max(int(x), 0), self.N - 1)
        w = min(max(x - i, 0.0), 1.0)
        return self.values[i] + w * (self.values[i + 1] - self.values[i])


@cache
def film_table() -> _FilmTable:
    return _FilmTable()


class Network:
    """The six bodies' heat flows for one parameter set, stepped with classical Runge–Kutta."""

    def __init__(self, pp: PhysicalParameters) -> None:
        self.parameters = pp
        self.capacity = [pp.capacity_j_per_c[b] for b in BODIES]
        self._table = film_table()
        self._air = [(BODIES.index(b), u / self._table(pp.film_c[b])) for b, u in pp.convection_w_per_c.items()]
        self._links = [(BODIES.index(i), BODIES.index(j), u) for (i, j), u in pp.conduction_w_per_c.items()]
        self._radiation = pp.radiation_m2 * STEFAN_BOLTZMANN
        self._drum = BODIES.index("drum")

    def sources(self, braking_power_w: float, load_speed_ratio: float) -> list[float]:
        """Heat into each body (W): braking into the drum, bearings and hysteresis by load × speed."""
        pp = self.parameters
        q = [0.0] * len(BODIES)
        q[BODIES.index("beam")] = pp.friction_w * load_speed_ratio
        q[self._drum] = braking_power_w
        for body, watts in pp.hysteresis_w.items():
            q[BODIES.index(body)] = watts * load_speed_ratio
        return q

    def rates(self, T: list[float], ambient: float, sources: list[float]) -> tuple[list[float], float]:
        """dT/dt of each body (°C/s) and the heat lost to the air now (W)."""
        q = list(sources)
        for i, j, u in self._links:
            flow = u * (T[i] - T[j])
            q[i] -= flow
            q[j] += flow
        lost, table = 0.0, self._table
        for i, u in self._air:
            out = u * table((T[i] + ambient) / 2) * (T[i] - ambient)
            q[i] -= out
            lost += out
        out = self._radiation * ((T[self._drum] + ZERO_C_K) ** 4 - (ambient + ZERO_C_K) ** 4)
        q[self._drum] -= out
        return [qi / c for qi, c in zip(q, self.capacity, strict=True)], lost + out

    def step(self, T: list[float], dt_s: float, braking_power_w: float, load_speed_ratio: float,
             ambient: float) -> tuple[list[float], float]:
        """The temperatures after ``dt_s`` (one RK4 step: the caller keeps it under MAX_SUBSTEP_S) and the
        heat lost meanwhile (J), with the inputs and the air held."""
        src, h, rates = self.sources(braking_power_w, load_speed_ratio), dt_s, self.rates
        k1, l1 = rates(T, ambient, src)
        k2, l2 = rates([t + 0.5 * h * k for t, k in zip(T, k1, strict=True)], ambient, src)
        k3, l3 = rates([t + 0.5 * h * k for t, k in zip(T, k2, strict=True)], ambient, src)
        k4, l4 = rates([t + h * k for t, k in zip(T, k3, strict=True)], ambient, src)
        new = [t + h / 6 * (a + 2 * b + 2 * c + d) for t, a, b, c, d in zip(T, k1, k2, k3, k4, strict=True)]
        return new, h / 6 * (l1 + 2 * l2 + 2 * l3 + l4)

    def steady(self, braking_power_w: float, load_speed_ratio: float, ambient: float) -> list[float]:
        """The steady temperatures at constant inputs and air."""
        src = self.sources(braking_power_w, load_speed_ratio)
        return _newton(lambda T: self.rates(T, ambient, src)[0], [ambient + 10.0] * len(BODIES))


class PhysicalThermal:
    """The physical plant's temperatures over a test in the lab; the lumped plant's interface (plc_sim.plant)."""

    kind = "physical"

    def __init__(self, wheel: str, ambient_c: float, warm: bool = False, seed: int = 0,
                 nominal: bool = False) -> None:
        self.wheel = wheel
        self.lab = Lab(ambient_c, seed, nominal)
        self.parameters = physical_parameters(wheel).varied(self.lab.factors(factor_names()))
        self.network = Network(self.parameters)
        self.capacity = self.network.capacity
        self.ambient_c = self.lab.ambient_c(0.0)
        self.t_s = 0.0
        free_roll = self.network.steady(0.0, 1.0, self.ambient_c)
        self.temperatures_c = list(free_roll) if warm else [self.ambient_c] * len(BODIES)
        self.free_roll_tyre_c = self._tyre_of(free_roll)
        self.heat_in_j = 0.0
        self.heat_lost_j = 0.0
        self.added_j = 0.0                  # drills' steps of temperature, outside the balance
        self._start_energy_j = self.energy_j()

    # -- what the sensors see -------------------------------------------------------------
    def temperature(self, body: str) -> float:
        """beam, shoe, rim; tyre is the camera's L1 average (bead and tread by mass); drum, bead, tread."""
        if body == "tyre":
            return self._tyre_of(self.temperatures_c)
        return self.temperatures_c[BODIES.index(body)]

    @property
    def max_tyre_c(self) -> float:
        """The camera's A1 region sits on the bead at the rim flange."""
        return self.temperatures_c[BODIES.index("bead")]

    @property
    def friction_surface_c(self) -> float:
        return self.temperatures_c[BODIES.index("drum")]

    @property
    def wheel_heat_w(self) -> float:
        """Hysteresis and bearing heat at the rated load and speed (W)."""
        return sum(self.parameters.hysteresis_w.values()) + self.parameters.friction_w

    def heat(self, body: str, by_c: float) -> None:
        """A drill's step of temperature: the tyre is bead and tread."""
        for name in ("bead", "tread") if body == "tyre" else (body,):
            i = BODIES.index(name)
            self.temperatures_c[i] += by_c
            self.added_j += self.capacity[i] * by_c

    @staticmethod
    def _tyre_of(temperatures: list[float]) -> float:
        f = data()["tyre"]["bead_mass_fraction"]
        return f * temperatures[BODIES.index("bead")] + (1 - f) * temperatures[BODIES.index("tread")]

    # -- energy -----------------------------------------------------------------------------
    def energy_j(self) -> float:
        """Heat held above 0 °C (J)."""
        return sum(c * t for c, t in zip(self.capacity, self.temperatures_c, strict=True))

    def balance(self) -> dict[str, float]:
        """Heat in, stored and lost since the start (J); ``residual_j`` is in − stored − lost."""
        stored = self.energy_j() - self._start_energy_j - self.added_j
        return {"in_j": self.heat_in_j, "stored_j": stored, "lost_j": self.heat_lost_j,
                "residual_j": self.heat_in_j - stored - self.heat_lost_j}

    # -- stepping ---------------------------------------------------------------------------
    def step(self, dt_s: float, braking_power_w: float, load_speed_ratio: float) -> None:
        """Advance ``dt_s`` with the inputs held; the air takes its value at each substep's start."""
        n = max(1, math.ceil(dt_s / MAX_SUBSTEP_S - 1e-9))
        h = dt_s / n
        heat_in = sum(self.network.sources(braking_power_w, load_speed_ratio))
        for _ in range(n):
            self.ambient_c = self.lab.ambient_c(self.t_s)
            self.temperatures_c, lost = self.network.step(self.temperatures_c, h, braking_power_w,
                                                          load_speed_ratio, self.ambient_c)
            self.heat_lost_j += lost
            self.heat_in_j += h * heat_in
            self.t_s += h


def factor_names() -> list[str]:
    """The paths the lab varies from test to test (plc_sim.lab)."""
    return [f"air:{b}" for b in ("beam", "drum", "rim", "bead", "tread")] + \
        [f"contact:{i}-{j}" for i, j in LINKS] + ["hysteresis"]


def _newton(rates: Any, start: list[float], tolerance_c: float = 1e-9) -> list[float]:
    """A root of ``rates`` by Newton's method with a numerical Jacobian (six bodies: numpy's solve)."""
    import numpy as np

    x = np.array(start, dtype=float)
    for _ in range(100):
        f = np.array(rates(list(x)))
        jac = np.empty((len(x), len(x)))
        for k in range(len(x)):
            dx = x.copy()
            dx[k] += 1e-3
            jac[:, k] = (np.array(rates(list(dx))) - f) / 1e-3
        step = np.linalg.solve(jac, -f)
        x += step
        if np.max(np.abs(step)) < tolerance_c:
            return [float(v) for v in x]
    raise ArithmeticError("the physical plant's steady state did not converge")

"""Dry air at a film temperature, for convection that depends on temperature (plc_sim.physical).

Sutherland's law for viscosity and conductivity and the ideal gas for density: three lines of a
textbook (White, Viscous Fluid Flow), cheaper to write than a property library's import in every
simulator process (CoolProp, thermo) and the same to 1 % over 0–300 °C.
"""

from __future__ import annotations

import math
import tomllib
from functools import cache
from importlib import resources

# The SI defines these exactly (2019); the Stefan–Boltzmann constant follows from them.
BOLTZMANN_J_PER_K = 1.380649e-23
PLANCK_J_S = 6.62607015e-34
LIGHT_M_PER_S = 299792458.0
STEFAN_BOLTZMANN = 2 * math.pi ** 5 * BOLTZMANN_J_PER_K ** 4 / (15 * PLANCK_J_S ** 3 * LIGHT_M_PER_S ** 2)
ZERO_C_K = 273.15


@cache
def _air() -> dict[str, float]:
    text = resources.files("plc_sim").joinpath("data/physical.toml").read_text()
    return dict(tomllib.loads(text)["air"])


def _sutherland(ref: float, s_k: float, t_k: float) -> float:
    t0 = _air()["reference_k"]
    return ref * (t_k / t0) ** 1.5 * (t0 + s_k) / (t_k + s_k)


def viscosity_pa_s(t_c: float) -> float:
    a = _air()
    return _sutherland(a["viscosity_ref_pa_s"], a["viscosity_sutherland_k"], t_c + ZERO_C_K)


def conductivity_w_per_m_c(t_c: float) -> float:
    a = _air()
    return _sutherland(a["conductivity_ref_w_per_m_c"], a["conductivity_sutherland_k"], t_c + ZERO_C_K)


def density_kg_per_m3(t_c: float) -> float:
    a = _air()
    return a["pressure_pa"] / (a["gas_constant_j_per_kg_k"] * (t_c + ZERO_C_K))


def prandtl(t_c: float) -> float:
    return viscosity_pa_s(t_c) * _air()["cp_j_per_kg_c"] / conductivity_w_per_m_c(t_c)


def film_factor(t_film_c: float) -> float:
    """h at a film temperature, up to the flow's own constant: forced convection, Nu ∝ Re^n·Pr^(1/3),
    so h ∝ k·(ρ/μ)^n·Pr^(1/3) at a given speed and length. A ratio of two of these scales a film
    coefficient from one film temperature to another."""
    n = _air()["reynolds_exponent"]
    return conductivity_w_per_m_c(t_film_c) * (density_kg_per_m3(t_film_c) / viscosity_pa_s(t_film_c)) ** n \
        * prandtl(t_film_c) ** (1 / 3)

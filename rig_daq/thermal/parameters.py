"""Parameter sets of the lumped model: read from data, capacities derived from masses."""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass
from functools import cache
from importlib import resources
from typing import Any

FOUR_DOF_KEYS = (
    "U_ba", "U_sb", "U_sa", "U_sr", "U_rt", "U_ra", "U_ta",
    "C_b", "C_s", "C_r", "C_t", "Q_friction", "Q_hysteresis",
)
FIVE_DOF_KEYS = ("U_vs", "U_vr", "U_va", "C_v")


class UnknownWheel(ValueError):
    """A wheel name that is not in the parameter data."""


@dataclass(frozen=True)
class Material:
    """Bulk properties of one material."""

    name: str
    k_w_per_m_c: float
    cp_j_per_kg_c: float
    density_kg_per_m3: float
    max_service_c: float | None = None


def unit_of(name: str) -> str:
    """A coefficient's unit by its name: U_* W/°C, C_* J/°C, Q_* W."""
    return {"U": "W/°C", "C": "J/°C", "Q": "W"}[name.split("_")[0]]


@dataclass(frozen=True)
class ThermalParameters:
    """Coefficients of the lumped model: U in W/°C, C in J/°C, Q in W.

    The five-DoF fields (virtual friction-surface node v) are None in the four-DoF model; there
    the shoe→rim path U_sr is used, in the five-DoF model the paths v→shoe, v→rim, v→air are.
    """

    U_ba: float
    U_sb: float
    U_sa: float
    U_sr: float
    U_rt: float
    U_ra: float
    U_ta: float
    C_b: float
    C_s: float
    C_r: float
    C_t: float
    Q_friction: float
    Q_hysteresis: float
    U_vs: float | None = None
    U_vr: float | None = None
    U_va: float | None = None
    C_v: float | None = None

    @property
    def dof(self) -> int:
        return 4 if self.C_v is None else 5

    def as_dict(self) -> dict[str, float]:
        keys = FOUR_DOF_KEYS if self.dof == 4 else FOUR_DOF_KEYS + FIVE_DOF_KEYS
        return {k: float(getattr(self, k)) for k in keys}

    def replace(self, **changes: float) -> ThermalParameters:
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(f"unknown parameter(s) {sorted(unknown)}; valid: {FOUR_DOF_KEYS + FIVE_DOF_KEYS}")
        return dataclasses.replace(self, **changes)

    def five_dof(self, C_s: float, U_vs: float) -> ThermalParameters:
        """The five-DoF variant of these parameters with the published split of the shoe.

        The four-DoF shoe capacity covered shoe and friction surface together, so the virtual
        node takes the remainder C_v = C_s(4-DoF) − C_s(5-DoF); it takes the shoe→rim path
        (U_vr = U_sr) and no air path of its own (U_va = 0), so that as U_vs grows the variant
        tends to the four-DoF model.
        """
        if self.dof == 5:
            return self
        return dataclasses.replace(self, C_s=C_s, C_v=self.C_s - C_s, U_vs=U_vs, U_vr=self.U_sr, U_va=0.0)


@dataclass(frozen=True)
class WheelSpec:
    """One tested wheel assembly: hardware (spec §3) and its four-DoF fit (spec §4.1)."""

    name: str
    layout: str
    rims_per_assembly: int
    rim: str
    rim_material: Material
    rim_mass_kg: float
    hub_thickness_mm: float
    tyre: str
    tyre_size: str
    tyre_mass_kg: float
    fitted: dict[str, float]
    published: dict[str, float]
    max_tyre: dict[str, float]
    braking_power_w: dict[str, float]

    @property
    def rim_assembly_mass_kg(self) -> float:
        return self.rims_per_assembly * self.rim_mass_kg

    @property
    def rim_volume_m3(self) -> float:
        return self.rim_assembly_mass_kg / self.rim_material.density_kg_per_m3

    @property
    def rim_capacity_j_per_c(self) -> float:
        return self.rim_assembly_mass_kg * self.rim_material.cp_j_per_kg_c

    @property
    def tyre_capacity_j_per_c(self) -> float:
        return self.rims_per_assembly * self.tyre_mass_kg * material("rubber").cp_j_per_kg_c

    def parameters(self) -> ThermalParameters:
        return ThermalParameters(
            **shared_parameters(), **self.fitted,
            C_r=self.rim_capacity_j_per_c, C_t=self.tyre_capacity_j_per_c,
        )


@cache
def _data() -> dict[str, Any]:
    text = resources.files("rig_daq.thermal").joinpath("data/wheels.toml").read_text()
    return tomllib.loads(text)


@cache
def material(name: str) -> Material:
    """A material of the data file; composites get rule-of-mixtures density and Cp."""
    raw = _data()["materials"][name]
    if "constituents" not in raw:
        return Material(name, raw["k_w_per_m_c"], raw["cp_j_per_kg_c"], raw["density_kg_per_m3"],
                        raw.get("max_service_c"))
    parts = raw["constituents"]
    density = sum(p["density_kg_per_m3"] * p["volume_fraction"] for p in parts)
    cp = sum(p["density_kg_per_m3"] * p["volume_fraction"] * p["cp_j_per_kg_c"] for p in parts) / density
    conductivities = raw["conductivities_w_per_m_c"]
    k = sum(conductivities) / len(conductivities)
    return Material(name, k, cp, density, raw.get("max_service_c"))


def shared_parameters() -> dict[str, float]:
    return dict(_data()["shared"])


def five_dof_defaults() -> dict[str, float]:
    return dict(_data()["five_dof"])


def max_tyre_validated_up_to_c() -> float:
    """Upper end of the temperatures the maximum-tyre model was validated on (spec §5)."""
    return float(_data()["max_tyre"]["validated_up_to_c"])


def fit_bounds() -> dict[str, tuple[float, float]]:
    return {k: (float(v[0]), float(v[1])) for k, v in _data()["fit_bounds"].items()}


def default_ambient_c() -> float:
    """The ambient T∞ assumed wherever none was measured (spec §4's 25 °C; data: [weights] reference_c)."""
    return float(_data()["weights"]["reference_c"])


def spec_weights() -> dict[str, float]:
    return dict(_data()["weights"])


def tested_wheels() -> tuple[str, ...]:
    return tuple(_data()["wheels"])


def derived_wheels() -> tuple[str, ...]:
    return tuple(_data()["derived"])


def all_wheels() -> tuple[str, ...]:
    return tested_wheels() + derived_wheels()


def check_wheel(name: str) -> str:
    if name not in all_wheels():
        raise UnknownWheel(f"unknown wheel {name!r}; choose from {', '.join(all_wheels())}")
    return name


@cache
def wheel_spec(name: str) -> WheelSpec:
    """The hardware and fit of a tested wheel."""
    if name not in tested_wheels():
        check_wheel(name)
        raise UnknownWheel(f"{name!r} is a derived wheel; tested wheels: {', '.join(tested_wheels())}")
    raw = _data()["wheels"][name]
    return WheelSpec(
        name=name, layout=raw["layout"], rims_per_assembly=_data()["layouts"][raw["layout"]],
        rim=raw["rim"], rim_material=material(raw["rim_material"]), rim_mass_kg=raw["rim_mass_kg"],
        hub_thickness_mm=raw["hub_thickness_mm"], tyre=raw["tyre"], tyre_size=raw["tyre_size"],
        tyre_mass_kg=raw["tyre_mass_kg"], fitted=dict(raw["fitted"]), published=dict(raw["published"]),
        max_tyre=dict(raw["max_tyre"]), braking_power_w=dict(raw["braking_power_w"]),
    )


def rim_material(name: str) -> Material:
    """The rim material of a tested or derived wheel."""
    if name in tested_wheels():
        return wheel_spec(name).rim_material
    return material(derivation(name)["rim_material"])


def derivation(name: str) -> dict[str, Any]:
    """How a derived wheel is built: its reference wheels and rim material."""
    check_wheel(name)
    return dict(_data()["derived"][name])


DEFAULT_AMBIENT_C = default_ambient_c()   # one ambient default: the model, the rig, the simulator, the CLI

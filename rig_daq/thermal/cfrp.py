"""Rim-material what-if (spec §4.3): a wheel's parameters built from tested wheels."""

from __future__ import annotations

from collections.abc import Sequence
from statistics import fmean

from .parameters import Material, ThermalParameters, WheelSpec, material, shared_parameters

# The brake side of the shoe→rim contact is always steel (the drum).
BRAKE_MATERIAL = "steel"
TYRE_MATERIAL = "rubber"


def contact_conductivity(a: Material, b: Material) -> float:
    """k̄ of a contact: the plain mean of the two materials' conductivities."""
    return (a.k_w_per_m_c + b.k_w_per_m_c) / 2.0


def shape_factors(wheel: WheelSpec) -> dict[str, float]:
    """A_c/L_e (m) of the shoe→rim and rim→tyre paths, backed out of the fitted U and k̄."""
    rim = wheel.rim_material
    return {
        "sr": wheel.fitted["U_sr"] / contact_conductivity(material(BRAKE_MATERIAL), rim),
        "rt": wheel.fitted["U_rt"] / contact_conductivity(rim, material(TYRE_MATERIAL)),
    }


def rim_variant(references: Sequence[WheelSpec], rim: Material,
                shared: dict[str, float] | None = None) -> ThermalParameters:
    """Parameters of a wheel like ``references`` (averaged) but with rims of ``rim``.

    Rim volume and conduction shape factors are averaged over the references; the rim mass is
    ρ·V̄, its capacity m·Cp; U_ra, U_ta and the tyre capacity are reference averages; axle and
    brake parameters are the shared ones (the published fit's, or ``shared``).
    """
    if not references:
        raise ValueError("a rim variant needs at least one reference wheel")
    volume_m3 = fmean(w.rim_volume_m3 for w in references)
    factors = [shape_factors(w) for w in references]
    return ThermalParameters(
        **(shared if shared is not None else shared_parameters()),
        U_sr=fmean(f["sr"] for f in factors) * contact_conductivity(material(BRAKE_MATERIAL), rim),
        U_rt=fmean(f["rt"] for f in factors) * contact_conductivity(rim, material(TYRE_MATERIAL)),
        U_ra=fmean(w.fitted["U_ra"] for w in references),
        U_ta=fmean(w.fitted["U_ta"] for w in references),
        C_r=rim.density_kg_per_m3 * volume_m3 * rim.cp_j_per_kg_c,
        C_t=fmean(w.tyre_capacity_j_per_c for w in references),
    )


def rim_variant_mass_kg(references: Sequence[WheelSpec], rim: Material) -> float:
    """Mass of the variant's rims per assembly (kg)."""
    return rim.density_kg_per_m3 * fmean(w.rim_volume_m3 for w in references)

"""Parameter data and what is derived from it."""

import math

import pytest

from rig_daq.thermal import (
    ThermalParameters,
    UnknownWheel,
    all_wheels,
    material,
    wheel_model,
    wheel_parameters,
    wheel_spec,
)
from rig_daq.thermal import tested_wheels as wheels_with_a_fit
from rig_daq.thermal.cfrp import rim_variant, rim_variant_mass_kg


@pytest.mark.parametrize("name", wheels_with_a_fit())
def test_rim_and_tyre_capacities_derived_match_published(name):
    spec = wheel_spec(name)
    params = spec.parameters()
    # The dissertation rounded to four significant digits.
    assert params.C_r == pytest.approx(spec.published["C_r"], rel=1e-3)
    assert params.C_t == pytest.approx(spec.published["C_t"], rel=1e-3)


def test_dual_wheels_count_two_rims_and_tyres():
    dual, single = wheel_spec("dual-steel"), wheel_spec("single-steel")
    assert dual.rims_per_assembly == 2 and single.rims_per_assembly == 1
    assert dual.rim_capacity_j_per_c == pytest.approx(2 * 32.5 * material("steel").cp_j_per_kg_c)


def test_cfrp_material_by_rule_of_mixtures_lies_between_constituents():
    cfrp = material("cfrp")
    assert 1130.0 < cfrp.density_kg_per_m3 < 1800.0
    assert 750.0 < cfrp.cp_j_per_kg_c < 1200.0
    assert cfrp.k_w_per_m_c == pytest.approx((5.8 + 4.3 + 2.9) / 3)
    assert cfrp.max_service_c == 120.0


@pytest.mark.parametrize("name", wheels_with_a_fit())
def test_rim_variant_with_own_material_reproduces_the_tested_wheel(name):
    """Fed one wheel and its own rim material, the spec §4.3 method gives that wheel back."""
    spec = wheel_spec(name)
    derived = rim_variant([spec], spec.rim_material)
    assert derived.as_dict() == pytest.approx(spec.parameters().as_dict(), rel=1e-12)


def test_cfrp_wheels_are_derived_from_both_references():
    steel, alu = wheel_spec("dual-steel"), wheel_spec("dual-aluminium")
    cfrp = wheel_parameters("dual-cfrp")
    volume = (steel.rim_volume_m3 + alu.rim_volume_m3) / 2
    assert rim_variant_mass_kg([steel, alu], material("cfrp")) == pytest.approx(
        volume * material("cfrp").density_kg_per_m3)
    # Averages of the references for the paths that do not depend on the rim material.
    assert cfrp.U_ta == pytest.approx((steel.fitted["U_ta"] + alu.fitted["U_ta"]) / 2)
    assert cfrp.C_t == pytest.approx((steel.tyre_capacity_j_per_c + alu.tyre_capacity_j_per_c) / 2)
    # A poorly conducting rim insulates the tyre from the brake: both conduction paths shrink.
    assert cfrp.U_sr < min(steel.fitted["U_sr"], alu.fitted["U_sr"])
    assert cfrp.U_rt < min(steel.fitted["U_rt"], alu.fitted["U_rt"])
    # Lighter than either metal rim.
    assert cfrp.C_r < steel.rim_capacity_j_per_c


def test_every_wheel_builds_both_variants():
    for name in all_wheels():
        for dof in (4, 5):
            m = wheel_model(name, dof=dof)
            assert m.A.shape == m.B.shape == (dof, dof)
            assert len(m.parameters.as_dict()) == 13 + (4 if dof == 5 else 0)


def test_five_dof_keeps_total_shoe_capacity_and_the_published_shoe_part():
    four, five = wheel_parameters("dual-steel"), wheel_parameters("dual-steel", dof=5)
    assert five.C_s == 17340.0
    assert five.C_s + five.C_v == pytest.approx(four.C_s)


def test_unknown_wheel_and_parameter_are_named():
    with pytest.raises(UnknownWheel, match="choose from dual-steel"):
        wheel_model("dual-titanium")
    with pytest.raises(ValueError, match="unknown parameter"):
        wheel_model("dual-steel", U_xx=3.0)
    with pytest.raises(ValueError, match="dof"):
        wheel_model("dual-steel", dof=3)


def test_overrides_replace_parameters():
    m = wheel_model("dual-steel", U_sr=20.0)
    assert isinstance(m.parameters, ThermalParameters)
    assert m.parameters.U_sr == 20.0 and math.isclose(m.A[1, 2], -20.0)

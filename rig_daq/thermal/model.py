"""The wheel assembly as a lumped network (spec §4): four bodies, or five with node v."""

from __future__ import annotations

from .cfrp import rim_variant
from .network import Link, ThermalNetwork
from .parameters import (
    ThermalParameters,
    check_wheel,
    derivation,
    five_dof_defaults,
    material,
    tested_wheels,
    wheel_spec,
)


class WheelModel(ThermalNetwork):
    """Lumped model of one wheel assembly; state order beam, shoe, (virtual,) rim, tyre."""

    def __init__(self, parameters: ThermalParameters, name: str = "custom") -> None:
        p = parameters
        self.name = name
        self.parameters = p
        heat = {"beam": p.Q_friction, "tyre": p.Q_hysteresis}
        if p.dof == 4:
            super().__init__(
                capacity_j_per_c={"beam": p.C_b, "shoe": p.C_s, "rim": p.C_r, "tyre": p.C_t},
                links=[Link("shoe", "beam", p.U_sb), Link("shoe", "rim", p.U_sr), Link("rim", "tyre", p.U_rt)],
                air_w_per_c={"beam": p.U_ba, "shoe": p.U_sa, "rim": p.U_ra, "tyre": p.U_ta},
                heat_w=heat, braking_node="shoe",
            )
        else:
            super().__init__(
                capacity_j_per_c={"beam": p.C_b, "shoe": p.C_s, "virtual": p.C_v, "rim": p.C_r, "tyre": p.C_t},
                links=[Link("shoe", "beam", p.U_sb), Link("virtual", "shoe", p.U_vs),
                       Link("virtual", "rim", p.U_vr), Link("rim", "tyre", p.U_rt)],
                air_w_per_c={"beam": p.U_ba, "shoe": p.U_sa, "virtual": p.U_va, "rim": p.U_ra, "tyre": p.U_ta},
                heat_w=heat, braking_node="virtual",
            )

    @property
    def dof(self) -> int:
        return self.parameters.dof

    def __repr__(self) -> str:
        return f"WheelModel({self.name!r}, dof={self.dof})"


def wheel_parameters(name: str, dof: int = 4) -> ThermalParameters:
    """Parameters of a tested or derived wheel (four-DoF fit, or its five-DoF variant)."""
    check_wheel(name)
    if dof not in (4, 5):
        raise ValueError(f"dof must be 4 or 5, got {dof}")
    if name in tested_wheels():
        params = wheel_spec(name).parameters()
    else:
        how = derivation(name)
        params = rim_variant([wheel_spec(w) for w in how["references"]], material(how["rim_material"]))
    return params.five_dof(**five_dof_defaults()) if dof == 5 else params


def wheel_model(name: str, dof: int = 4, **overrides: float) -> WheelModel:
    """The lumped model of a wheel, e.g. ``wheel_model("dual-steel")``; overrides replace parameters."""
    params = wheel_parameters(name, dof)
    if overrides:
        params = params.replace(**overrides)
    return WheelModel(params, name)

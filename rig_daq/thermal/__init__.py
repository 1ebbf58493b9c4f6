"""The lumped-mass thermal model of the wheel assembly (spec §3–5)."""

from . import profiles
from .max_tyre import MaxTyreModel, max_tyre_model
from .model import WheelModel, wheel_model, wheel_parameters
from .network import Link, ThermalNetwork
from .parameters import (
    DEFAULT_AMBIENT_C,
    ThermalParameters,
    UnknownWheel,
    all_wheels,
    derived_wheels,
    material,
    tested_wheels,
    wheel_spec,
)

__all__ = [
    "DEFAULT_AMBIENT_C",
    "Link", "MaxTyreModel", "ThermalNetwork", "ThermalParameters", "UnknownWheel", "WheelModel",
    "all_wheels", "derived_wheels", "material", "max_tyre_model", "profiles",
    "tested_wheels", "wheel_model", "wheel_parameters", "wheel_spec",
]

"""The lumped-mass thermal model of the wheel assembly (spec §3–5).

Its names load with the module that holds them (PEP 562): the wheel catalogue (``parameters``)
needs neither scipy nor pandas, so a command that only names wheels starts in a fraction of a
second; the model's modules load what they need when first used.
"""

from __future__ import annotations

import importlib
from typing import Any

_WHERE = {
    "profiles": None,
    "MaxTyreModel": "max_tyre", "max_tyre_model": "max_tyre",
    "WheelModel": "model", "wheel_model": "model", "wheel_parameters": "model",
    "Link": "network", "ThermalNetwork": "network",
    **dict.fromkeys(("DEFAULT_AMBIENT_C", "ThermalParameters", "UnknownWheel", "all_wheels", "derived_wheels",
                     "material", "tested_wheels", "wheel_spec"), "parameters"),
}

__all__ = sorted(_WHERE)


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    module = importlib.import_module(f".{_WHERE[name] or name}", __name__)
    value = module if _WHERE[name] is None else getattr(module, name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_WHERE))

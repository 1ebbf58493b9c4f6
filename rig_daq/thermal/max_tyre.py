"""Maximum tyre temperature (camera region A1, spec §5): an over-damped second-order lag.

ΔT(s)/P_b(s) = 1 / (K·(τ1·s + 1)·(τ2·s + 1)). The dual wheels have τ1 = τ2 (critically damped):
the published closed form divides by zero there, so the step uses its limit, and profiles run
through two cascaded first-order lags, which hold for every pair of time constants.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .network import as_power_profile, as_time_grid
from .parameters import check_wheel, max_tyre_validated_up_to_c, tested_wheels, wheel_spec
from .recurrence import first_order

if TYPE_CHECKING:
    import pandas as pd

# Below this relative gap between τ1 and τ2 the step uses the critical form at their mean:
# its error is O(gap²) (the response is symmetric in τ1, τ2), where the general form would lose
# digits to cancellation as eps/gap.
_CRITICAL_GAP = 1e-4


@dataclass(frozen=True)
class MaxTyreModel:
    """Rise of the maximum tyre temperature over its initial value under braking power."""

    tau1_s: float
    tau2_s: float
    K_w_per_c: float
    validated_up_to_c: float = float("inf")

    def __post_init__(self) -> None:
        if not (self.tau1_s > 0 and self.tau2_s > 0 and self.K_w_per_c > 0):
            raise ValueError("τ1, τ2 and K must all be > 0")

    def step_rise_c(self, t_s: object, braking_power_w: float) -> np.ndarray:
        """ΔT(t) after a braking step of ``braking_power_w`` at t = 0 (closed form)."""
        t = np.asarray(t_s, dtype=float)
        t1, t2 = self.tau1_s, self.tau2_s
        gain = braking_power_w / self.K_w_per_c
        if abs(t1 - t2) <= _CRITICAL_GAP * max(t1, t2):
            tau = (t1 + t2) / 2.0
            return gain * (1.0 - (1.0 + t / tau) * np.exp(-t / tau))
        s1, s2 = -1.0 / t1, -1.0 / t2
        return gain * (s2 / (s1 - s2) * np.exp(s1 * t) - s1 / (s1 - s2) * np.exp(s2 * t) + 1.0)

    def rise_c(self, t_s: object, braking_power_w: object) -> np.ndarray:
        """ΔT on ``t_s`` for any power profile held over each interval, from rest at t_s[0].

        Exact on any grid, for every pair of time constants: the first lag m (τ1) and the rise y
        (τ2, driven by m) over a step h with u = P/K held: m' = a1·m + (1 − a1)·u and
        y' = a2·y + (1 − a2)·u + q·(m − u), q = τ1·(a1 − a2)/(τ1 − τ2) = (h/τ2)·(a1 − a2)/δ with
        δ = h·(τ1 − τ2)/(τ1·τ2): (h/τ)·exp(−h/τ) at τ1 = τ2, and no digits lost near it (expm1).
        """
        t = as_time_grid(t_s)
        u = as_power_profile(braking_power_w, t.size)[:-1] / self.K_w_per_c
        h = np.diff(t)
        r1, r2 = h / self.tau1_s, h / self.tau2_s
        delta = r2 - r1
        # a1 − a2, written so that neither factor overflows whichever τ is the longer
        gap = np.where(delta >= 0.0, -np.exp(-r1) * np.expm1(-delta), np.exp(-r2) * np.expm1(delta))
        with np.errstate(invalid="ignore", divide="ignore"):
            q = np.where(delta == 0.0, r2 * np.exp(-r2), r2 * gap / delta)
        m = first_order(r1, -np.expm1(-r1) * u, 0.0)
        return first_order(r2, -np.expm1(-r2) * u + q * (m[:-1] - u), 0.0)

    def simulate(self, t_s: object, braking_power_w: object, initial_c: float) -> pd.Series:
        """Absolute maximum tyre temperature (°C) = initial + ΔT, indexed by ``t_s``."""
        import pandas as pd  # here: the simulator's plant needs no pandas (~0.5 s of import)

        t = as_time_grid(t_s)
        return pd.Series(initial_c + self.rise_c(t, braking_power_w), index=pd.Index(t, name="t_s"),
                         name="tyre_max_c")


def max_tyre_model(name: str) -> MaxTyreModel:
    """The published second-order fit of a tested wheel."""
    check_wheel(name)
    if name not in tested_wheels():
        raise ValueError(f"no maximum-tyre fit for {name!r}: it exists for the tested wheels "
                         f"{', '.join(tested_wheels())}")
    raw = wheel_spec(name).max_tyre
    return MaxTyreModel(raw["tau1_s"], raw["tau2_s"], raw["K_w_per_c"],
                        max_tyre_validated_up_to_c())

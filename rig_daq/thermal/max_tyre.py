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

    def _state_space(self) -> tuple[np.ndarray, np.ndarray]:
        t1, t2 = self.tau1_s, self.tau2_s
        a = np.array([[-1.0 / t1, 0.0], [1.0 / t2, -1.0 / t2]])
        b = np.array([[1.0 / (self.K_w_per_c * t1)], [0.0]])
        return a, b

    def rise_c(self, t_s: object, braking_power_w: object) -> np.ndarray:
        """ΔT on ``t_s`` for any power profile held over each interval, from rest at t_s[0]."""
        t = as_time_grid(t_s)
        p = as_power_profile(braking_power_w, t.size)
        a, b = self._state_space()
        c = np.array([[0.0, 1.0]])
        h = np.diff(t)
        if h.size and np.allclose(h, h[0], rtol=1e-9, atol=0.0):
            # here, not at the top: scipy.signal costs ~1 s to import in every simulator process
            from scipy.signal import cont2discrete, lfilter, ss2tf

            ad, bd, cd, dd, _ = cont2discrete((a, b, c, np.zeros((1, 1))), h[0], method="zoh")
            num, den = ss2tf(ad, bd, cd, dd)
            return lfilter(num[0], den, p)
        from scipy.linalg import expm  # here too: scipy.linalg is 0.3 s of the scan loop's import otherwise

        out = np.zeros(t.size)
        x = np.zeros(2)
        block = np.zeros((3, 3))
        block[:2, :2], block[:2, 2:] = a, b
        for k, dt in enumerate(h):
            m = expm(block * dt)
            x = m[:2, :2] @ x + m[:2, 2] * p[k]
            out[k + 1] = x[1]
        return out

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

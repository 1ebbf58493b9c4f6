"""The lab around the physical plant: air that drifts over a test, and tests a few percent apart.

Seeded by the test: the same seed gives the same day. ``nominal`` is the lab without either (the
air constant at the start value, every factor 1), for calibration and model-exact comparisons.
"""

from __future__ import annotations

import math
import random
from collections.abc import Iterable

EIGHT_HOURS_S = 8 * 3600.0


class Lab:
    """The ambient air over a test (°C) and the day's factors on the plant's paths."""

    def __init__(self, start_c: float, seed: int = 0, nominal: bool = False) -> None:
        from .physical import data  # physical imports this module

        self.start_c, self.nominal = float(start_c), nominal
        self.settings = dict(data()["lab"])
        self._rng = random.Random(f"lab:{seed}")   # the stdlib's generator: cheap per draw, seeded by a string
        self.drift_c_per_s = 0.0 if nominal else \
            self._rng.uniform(-1, 1) * self.settings["ambient_drift_c"] / EIGHT_HOURS_S
        self._wander_c, self._wander_t_s = 0.0, 0.0

    def factors(self, names: Iterable[str]) -> dict[str, float]:
        """A factor about 1 for each path named ``air:…``, ``contact:…`` or ``hysteresis`` (clipped to ±3 sd)."""
        spread = {"air": self.settings["air_path_spread"], "contact": self.settings["contact_spread"],
                  "hysteresis": self.settings["hysteresis_spread"]}
        out = {}
        for name in names:
            sd = 0.0 if self.nominal else spread[name.split(":")[0]]
            out[name] = 1.0 + max(-3 * sd, min(3 * sd, self._rng.gauss(0.0, sd))) if sd else 1.0
        return out

    def ambient_c(self, t_s: float) -> float:
        """The air at ``t_s``: the start value, the day's drift, and a slow wander (Ornstein–Uhlenbeck,
        drawn exactly over each interval asked for; the times must not go back)."""
        if self.nominal:
            return self.start_c
        dt = t_s - self._wander_t_s
        if dt > 0:
            tau, sd = self.settings["ambient_wander_tau_s"], self.settings["ambient_wander_c"]
            keep = math.exp(-dt / tau)
            self._wander_c = self._wander_c * keep + sd * math.sqrt(1 - keep * keep) * self._rng.gauss(0.0, 1.0)
            self._wander_t_s = t_s
        return self.start_c + self.drift_c_per_s * t_s + self._wander_c

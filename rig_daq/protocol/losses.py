"""The free-roll losses: a least-squares line of driving power against tyre temperature."""

from __future__ import annotations

import math

LOSS_FIT_SKIP_S = 300.0      # spin-up transients out of the free-roll loss fit
LOSS_FIT_MIN_SPAN_C = 2.0    # below this tyre-temperature spread the losses are taken as constant


def free_roll_losses_w(free_roll_w: float, slope_w_per_c: float, reference_tyre_c: float, tyre_c: object) -> object:
    """The free-roll losses at tyre temperature ``tyre_c`` (a number or an array): the end-of-free-roll
    power moved along the fitted slope. spec §2: they fall as the rig warms."""
    return free_roll_w + slope_w_per_c * (tyre_c - reference_tyre_c)


class LossFit:
    """Least-squares line of free-roll driving power against tyre temperature, in O(1) memory."""

    def __init__(self) -> None:
        self.n, self._sx, self._sy, self._sxx, self._sxy = 0, 0.0, 0.0, 0.0, 0.0
        self._low, self._high = math.inf, -math.inf

    def add(self, x: float, y: float) -> None:
        self.n += 1
        self._sx += x
        self._sy += y
        self._sxx += x * x
        self._sxy += x * y
        self._low, self._high = min(self._low, x), max(self._high, x)

    def slope(self) -> float:
        """W per °C; 0 when the tyre did not warm enough during free roll to tell."""
        if self.n < 10 or self._high - self._low < LOSS_FIT_MIN_SPAN_C:
            return 0.0
        denominator = self.n * self._sxx - self._sx ** 2
        return (self.n * self._sxy - self._sx * self._sy) / denominator if denominator > 0 else 0.0

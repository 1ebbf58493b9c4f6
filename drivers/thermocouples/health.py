"""Per-channel checks on top of a source's own status: frozen channels and implausible jumps."""

from __future__ import annotations

from dataclasses import dataclass

from .sample import TcSample, TcStatus


@dataclass(frozen=True)
class HealthLimits:
    frozen_after_s: float = 30.0        # a live J junction with its noise never holds this long...
    frozen_band_c: float = 0.01         # ...within this band (below the high-resolution LSB of 0.0078 °C ×2)
    max_rate_c_per_s: float = 5.0       # the brake heats at < 0.1 °C/s at 4 kW: 5 °C/s is a fault
    jump_margin_c: float = 5.0          # allowance for noise and the ±2.2 °C accuracy
    plausible_c: tuple[float, float] = (-40.0, 600.0)


class ChannelHealth:
    """Watches one channel's OK samples; flags FROZEN or IMPLAUSIBLE ones."""

    def __init__(self, limits: HealthLimits | None = None) -> None:
        self.limits = lim = limits or HealthLimits()
        # the limits as plain floats: check() runs for each channel at 10 Hz
        self._low, self._high = lim.plausible_c
        self._rate, self._margin = lim.max_rate_c_per_s, lim.jump_margin_c
        self._band, self._frozen_after = lim.frozen_band_c, lim.frozen_after_s
        self._anchor: tuple[float, float] | None = None   # (since, value) the channel has stayed near
        self._last: tuple[float, float] | None = None

    def check(self, sample: TcSample) -> TcSample:
        if sample.status is not TcStatus.OK:
            return sample
        t, value = sample.t_s, sample.temperature_c
        if not self._low <= value <= self._high:   # NaN fails this too
            low, high = self._low, self._high
            return sample.flagged(TcStatus.IMPLAUSIBLE, f"{value:.1f} °C is outside [{low:g}, {high:g}] °C")
        last = self._last
        if last is not None:
            t0, v0 = last
            allowed = self._rate * (t - t0 if t > t0 else 0.0) + self._margin
            if abs(value - v0) > allowed:
                return sample.flagged(TcStatus.IMPLAUSIBLE,
                                      f"jumped {value - v0:+.1f} °C in {t - t0:.2f} s (allowed {allowed:.1f})")
        self._last = (t, value)
        # frozen: every sample since the anchor within the band of it (O(1) per sample)
        anchor = self._anchor
        if anchor is None or abs(value - anchor[1]) > self._band:
            self._anchor = (t, value)
        elif t - anchor[0] >= self._frozen_after:
            return sample.flagged(TcStatus.FROZEN, f"unchanged within {self._band:g} °C for "
                                                   f"{t - anchor[0]:.0f} s")
        return sample

"""Raw FLIR counts ⇄ object temperature: the Planck and atmosphere model of FLIR's radiometry.

The same expressions as flyr (and ExifTool's FLIR notes), vectorised over whole images, both
ways: the reader turns counts into °C, the simulator's writer turns °C into counts.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

KELVIN = 273.15


@dataclass(frozen=True)
class Radiometry:
    """CameraInfo values that the conversion needs (temperatures in kelvin)."""

    emissivity: float
    object_distance_m: float
    reflected_k: float
    atmosphere_k: float
    ir_window_k: float
    ir_window_transmission: float
    relative_humidity: float
    planck_r1: float
    planck_r2: float
    planck_b: float
    planck_f: float
    planck_o: float
    atmospheric_alpha1: float
    atmospheric_alpha2: float
    atmospheric_beta1: float
    atmospheric_beta2: float
    atmospheric_x: float

    @classmethod
    def from_camera_info(cls, info: Mapping[str, float]) -> Radiometry:
        return cls(**{k: float(info[k]) for k in cls.__dataclass_fields__})

    def overridden(self, emissivity: float | None = None, reflected_c: float | None = None) -> Radiometry:
        changes = {}
        if emissivity is not None:
            if not 0.0 < emissivity <= 1.0:
                raise ValueError(f"emissivity must be in (0, 1], got {emissivity}")
            changes["emissivity"] = float(emissivity)
        if reflected_c is not None:
            changes["reflected_k"] = float(reflected_c) + KELVIN
        return replace(self, **changes)

    def _planck_raw(self, t_k: float | np.ndarray) -> float | np.ndarray:
        return self.planck_r1 / (self.planck_r2 * (np.exp(self.planck_b / t_k) - self.planck_f)) - self.planck_o

    def _transmission(self) -> float:
        t_atm_c = self.atmosphere_k - KELVIN
        water = self.relative_humidity * math.exp(
            1.5587 + 0.06939 * t_atm_c - 0.00027816 * (self.atmosphere_k - 273.17) ** 2
            + 0.00000068455 * t_atm_c ** 3)

        def atmos(alpha: float, beta: float) -> float:
            return math.exp(-math.sqrt(self.object_distance_m / 2.0) * (alpha + beta * math.sqrt(water)))

        x = self.atmospheric_x
        return x * atmos(self.atmospheric_alpha1, self.atmospheric_beta1) + \
            (1 - x) * atmos(self.atmospheric_alpha2, self.atmospheric_beta2)

    def _terms(self) -> tuple[float, float]:
        """(gain, offset): raw_object = counts / gain − offset."""
        e, tau, w = self.emissivity, self._transmission(), self.ir_window_transmission
        term3 = e * tau * w
        offset = math.fsum([
            (1 - tau) / e / tau * self._planck_raw(self.atmosphere_k),          # atmosphere, path 1
            (1 - tau) / term3 / tau * self._planck_raw(self.atmosphere_k),      # atmosphere, path 2
            (1 - w) / term3 * self._planck_raw(self.ir_window_k),               # window emission
            (1 - e) / e * self._planck_raw(self.reflected_k),                   # reflected
        ])
        return e * tau * w * tau, offset

    def to_celsius(self, counts: np.ndarray) -> np.ndarray:
        gain, offset = self._terms()
        raw_object = counts.astype(np.float64) / gain - offset
        return self.planck_b / np.log(self.planck_r1 / (self.planck_r2 * (raw_object + self.planck_o))
                                      + self.planck_f) - KELVIN

    def to_counts(self, celsius: np.ndarray) -> np.ndarray:
        """Sensor counts (float) an object at ``celsius`` gives; the writer rounds them."""
        gain, offset = self._terms()
        return (self._planck_raw(np.asarray(celsius, dtype=np.float64) + KELVIN) + offset) * gain


# A FLIR T640's calibration, as its files carry it (typical values of that camera family).
T640 = Radiometry(
    emissivity=0.95, object_distance_m=1.0, reflected_k=20.0 + KELVIN, atmosphere_k=20.0 + KELVIN,
    ir_window_k=20.0 + KELVIN, ir_window_transmission=1.0, relative_humidity=0.5,
    planck_r1=17096.453, planck_r2=0.046642166, planck_b=1428.0, planck_f=1.0, planck_o=-342.0,
    atmospheric_alpha1=0.006569, atmospheric_alpha2=0.01262, atmospheric_beta1=-0.002276,
    atmospheric_beta2=-0.00667, atmospheric_x=1.9,
)

"""What the rig's sensors make of the plant: thermocouples, and the tyre image for the camera."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from drivers.camera.regions import TyreGeometry
from drivers.thermocouples import THERMOCOUPLES
from rig_daq.thermal.parameters import spec_weights

from .plant import Plant, constants


class Thermocouples:
    """Beam at the hot end (spec §4 weighting), shoe on the inner face, axle bolt; each with a
    fixed offset within the rated accuracy and noise."""

    def __init__(self, rng: np.random.Generator) -> None:
        s = constants()["sensors"]
        self.rng = rng
        self.noise_c = s["thermocouple_noise_c"]
        self.offset_c = dict(zip(THERMOCOUPLES, rng.uniform(-1, 1, 3) * s["thermocouple_accuracy_c"], strict=True))
        weights = spec_weights()   # spec §4: beam average = W_b·measured + (1 − W_b)·T_ref
        self.beam_weight = weights["W_b"]
        self.beam_reference_c = weights["reference_c"]
        self.bolt_fraction = s["bolt_fraction"]

    def true_c(self, plant: Plant) -> dict[str, float]:
        """Junction temperatures without sensor error."""
        beam_avg, shoe = plant.temperature("beam"), plant.temperature("shoe")
        hot_end = self.beam_reference_c + (beam_avg - self.beam_reference_c) / self.beam_weight
        return {"beam": hot_end, "shoe": shoe, "bolt": beam_avg + self.bolt_fraction * (shoe - beam_avg)}

    def read_c(self, plant: Plant) -> dict[str, float]:
        noise, scale = self.rng.standard_normal(3).tolist(), self.noise_c   # floats: cheaper sums than numpy's
        true, offset = self.true_c(plant), self.offset_c
        return {name: true[name] + offset[name] + n * scale for name, n in zip(THERMOCOUPLES, noise, strict=True)}


def tyre_image(shape: tuple[int, int], geometry: TyreGeometry, targets: Mapping[str, float],
               ambient_c: float, rng: np.random.Generator | None = None, noise_c: float = 0.0) -> np.ndarray:
    """A sidewall image whose L1 mean, A1 mean and A2 mean are exactly the targets.

    Pixels are laid out along L1: rim side before it (rim temperature), the band near the bead
    hottest, falling towards the tread, ambient beyond. Noise, if any, is removed again from each
    measured set of pixels, so the camera statistics carry no noise of their own.
    """
    geometry.check(shape, "simulated camera")
    _check_apart(geometry)
    height, width = shape
    tyre, hottest, rim = targets["tyre_avg_c"], targets["tyre_max_c"], targets["rim_c"]
    (x0, y0), (x1, y1) = geometry.line_l1
    dx, dy = x1 - x0, y1 - y0
    y, x = np.mgrid[0:height, 0:width]
    s = ((x - x0) * dx + (y - y0) * dy) / float(dx * dx + dy * dy)      # 0 at the bead, 1 at the tread
    img = np.where(s < 0, rim, np.where(s > 1, ambient_c, hottest + (2 * tyre - 2 * hottest) * s))
    if rng is not None and noise_c > 0:
        img = img + rng.standard_normal(shape) * noise_c
    ax, ay, aw, ah = geometry.region_a2
    img[ay:ay + ah, ax:ax + aw] += rim - img[ay:ay + ah, ax:ax + aw].mean()
    bx, by, bw, bh = geometry.region_a1
    img[by:by + bh, bx:bx + bw] += hottest - img[by:by + bh, bx:bx + bw].mean()
    rows, cols = geometry.line_pixels()
    in_a1 = (cols >= bx) & (cols < bx + bw) & (rows >= by) & (rows < by + bh)
    free = ~in_a1
    if free.any():
        needed = tyre * rows.size - img[rows[in_a1], cols[in_a1]].sum()
        img[rows[free], cols[free]] += needed / free.sum() - img[rows[free], cols[free]].mean()
    return img


def _check_apart(geometry: TyreGeometry) -> None:
    """A2 must share no pixel with A1 or L1, or the image cannot give each its own mean."""
    ax, ay, aw, ah = geometry.region_a2
    bx, by, bw, bh = geometry.region_a1
    if ax < bx + bw and bx < ax + aw and ay < by + bh and by < ay + ah:
        raise ValueError("simulated camera: regions A1 and A2 overlap")
    rows, cols = geometry.line_pixels()
    if ((cols >= ax) & (cols < ax + aw) & (rows >= ay) & (rows < ay + ah)).any():
        raise ValueError("simulated camera: line L1 crosses region A2")

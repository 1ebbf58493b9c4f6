"""The tyre statistics of spec §1 on a thermal image: line L1, regions A1 and A2.

L1 (bead → tread) average = tyre temperature; A1 (hottest band near the bead) average =
maximum tyre temperature; A2 (outer rim edge) average = rim temperature. The geometry is the
rig config's (pixel coordinates, x to the right, y down).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from drivers.config import CameraConfig

Point = tuple[int, int]
Rect = tuple[int, int, int, int]


@dataclass(frozen=True)
class TyreGeometry:
    line_l1: tuple[Point, Point]
    region_a1: Rect
    region_a2: Rect

    @classmethod
    def from_config(cls, config: CameraConfig) -> TyreGeometry:
        return cls(config.line_l1, config.region_a1, config.region_a2)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> TyreGeometry:
        """From run.json's ``camera`` (``camera_geometry``); KeyError or ValueError when it is not one."""
        (x0, y0), (x1, y1) = data["line_l1"]
        a1, a2 = (tuple(int(v) for v in data[k]) for k in ("region_a1", "region_a2"))
        if len(a1) != 4 or len(a2) != 4:
            raise ValueError("a region is x, y, width, height")
        return cls(((int(x0), int(y0)), (int(x1), int(y1))), a1, a2)

    def check(self, shape: tuple[int, int], source: str = "image") -> None:
        """ValueError naming the element that does not fit an image of ``shape`` (rows, columns)."""
        height, width = shape
        for name, (x, y) in (("L1 start", self.line_l1[0]), ("L1 end", self.line_l1[1])):
            if not (0 <= x < width and 0 <= y < height):
                raise ValueError(f"{source}: {name} ({x}, {y}) is outside the {width}×{height} image")
        for name, (x, y, w, h) in (("A1", self.region_a1), ("A2", self.region_a2)):
            if w <= 0 or h <= 0 or x < 0 or y < 0 or x + w > width or y + h > height:
                raise ValueError(f"{source}: region {name} (x {x}, y {y}, {w}×{h}) does not fit the "
                                 f"{width}×{height} image")

    def line_pixels(self) -> tuple[np.ndarray, np.ndarray]:
        """(rows, columns) of the pixels along L1, one per step of the longer axis."""
        (x0, y0), (x1, y1) = self.line_l1
        n = max(abs(x1 - x0), abs(y1 - y0)) + 1
        return (np.rint(np.linspace(y0, y1, n)).astype(int), np.rint(np.linspace(x0, x1, n)).astype(int))


def camera_geometry(config: CameraConfig) -> dict[str, Any]:
    """What a run records of the camera (run.json ``camera``), for its report to draw L1/A1/A2."""
    return {"line_l1": [list(p) for p in config.line_l1], "region_a1": list(config.region_a1),
            "region_a2": list(config.region_a2), "emissivity": config.emissivity, "reflected_c": config.reflected_c}


def region_mean(celsius: np.ndarray, rect: Rect) -> float:
    x, y, w, h = rect
    return float(celsius[y:y + h, x:x + w].mean())


def tyre_statistics(celsius: np.ndarray, geometry: TyreGeometry, source: str = "image") -> dict[str, float]:
    """``tyre_avg_c`` (L1), ``tyre_max_c`` (A1) and ``rim_c`` (A2) of one image."""
    geometry.check(celsius.shape, source)
    rows, cols = geometry.line_pixels()
    return {
        "tyre_avg_c": float(celsius[rows, cols].mean()),
        "tyre_max_c": region_mean(celsius, geometry.region_a1),
        "rim_c": region_mean(celsius, geometry.region_a2),
    }


def draw_geometry(ax: Any, celsius: np.ndarray, geometry: TyreGeometry) -> Any:
    """The image on the matplotlib axes ``ax`` with L1, A1 and A2 drawn and their values; the image artist."""
    import matplotlib.patheffects as effects
    from matplotlib.patches import Rectangle

    outline = [effects.withStroke(linewidth=3, foreground="black")]
    stats = tyre_statistics(celsius, geometry)
    shown = ax.imshow(celsius, cmap="inferno")
    (x0, y0), (x1, y1) = geometry.line_l1
    ax.plot([x0, x1], [y0, y1], color="cyan", lw=2)
    ax.annotate(f"L1 tyre {stats['tyre_avg_c']:.1f} °C", (x1, y1), color="cyan", xytext=(6, 0),
                textcoords="offset points", fontsize=10, fontweight="bold", path_effects=outline)
    for name, rect, colour, key in (("A1 max tyre", geometry.region_a1, "lime", "tyre_max_c"),
                                    ("A2 rim", geometry.region_a2, "white", "rim_c")):
        x, y, w, h = rect
        ax.add_patch(Rectangle((x - 0.5, y - 0.5), w, h, fill=False, edgecolor=colour, lw=2))
        ax.annotate(f"{name} {stats[key]:.1f} °C", (x + w, y), color=colour, xytext=(6, 0),
                    textcoords="offset points", fontsize=10, fontweight="bold", va="top", path_effects=outline)
    ax.set_axis_off()
    return shown


def annotate(celsius: np.ndarray, geometry: TyreGeometry, path: str | Path, title: str = "") -> Path:
    """A PNG of the image with L1, A1 and A2 drawn and their values, to check the geometry."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 6.4), dpi=100)
    shown = draw_geometry(ax, celsius, geometry)
    fig.colorbar(shown, ax=ax, label="°C", shrink=0.8)
    ax.set_title(title or "camera geometry")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path

"""Decoding radiometric FLIR JPEGs: rig-daq's vectorised reader against flyr, on the same files.

Writes T640-size (640×480) and smaller images in both raw layouts (16-bit PNG, as a T640 stores
them, and plain little-endian counts), then times each reader (median of repeats) and prints the
speed ratio and the largest difference in °C. The last line projects both onto the 960 images of
an 8 h test (one every 30 s).

    python bench/camera.py [--repeats N]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
from _timing import median_time

from drivers.camera import read_flir_jpeg, read_flir_jpeg_flyr
from plc_sim.flir_export import write_flir_jpeg

IMAGES_IN_8H = 8 * 3600 // 30


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    rng = np.random.default_rng(1)
    print(f"{'size':>9s} {'raw':>4s} {'kB':>6s} {'write ms':>9s} {'ours ms':>8s} {'flyr ms':>8s} {'×flyr':>6s} "
          f"{'max Δ °C':>9s}")
    t640 = {}
    with tempfile.TemporaryDirectory() as tmp:
        for width, height in ((640, 480), (320, 240), (160, 120)):
            y, x = np.mgrid[0:height, 0:width]
            truth = 25 + 50 * np.exp(-((x - width / 2) ** 2 + (y - height / 2) ** 2) / (2 * (width / 4) ** 2))
            truth += rng.normal(0, 0.05, truth.shape)
            for raw_format in ("png", "raw"):
                path = Path(tmp) / f"IR_{width}_{raw_format}.jpg"
                write_s, _ = median_time(args.repeats, write_flir_jpeg, path, truth, raw_format=raw_format)
                ours_s, ours = median_time(args.repeats, read_flir_jpeg, path)
                flyr_s, ref = median_time(args.repeats, read_flir_jpeg_flyr, path)
                diff = float(np.abs(ours.celsius - ref.celsius).max())
                if width == 640:
                    t640[raw_format] = (ours_s, flyr_s)
                print(f"{width:4d}×{height:<4d} {raw_format:>4s} {path.stat().st_size / 1e3:6.0f} {write_s * 1e3:9.2f} "
                      f"{ours_s * 1e3:8.2f} {flyr_s * 1e3:8.2f} {flyr_s / ours_s:6.1f} {diff:9.1e}")
    ours_s, flyr_s = t640["png"]
    print(f"\n8 h test, {IMAGES_IN_8H} T640 PNG images: ours {ours_s * IMAGES_IN_8H:.1f} s, "
          f"flyr {flyr_s * IMAGES_IN_8H:.1f} s of decoding")


if __name__ == "__main__":
    main()

"""FLIR T640 images of an old test: radiometric JPEGs (time from EXIF) or FLIR Tools CSV exports.

A CSV export carries no capture time, so its frames are placed one camera interval apart
([camera].interval_s) and the whole sequence is put in time from the data (legacy.align).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drivers.camera.capture import CaptureTimeError, exif_original
from drivers.camera.flir import read_flir_jpeg
from drivers.camera.flir_tools import read_tools_csv
from drivers.camera.regions import TyreGeometry, tyre_statistics

from .mapping import LegacyMap
from .sources import LegacyFileError, Source, local_epoch

JPEG, CSV = (".jpg", ".jpeg"), (".csv",)


def exif_time(path: Path, legacy: LegacyMap) -> float:
    """Seconds since 1970 of an image's EXIF DateTimeOriginal, a time without offset read in the map's zone."""
    try:
        moment = exif_original(path)
    except CaptureTimeError as exc:
        raise LegacyFileError(path, str(exc)) from None
    if moment is None:
        raise LegacyFileError(path, "has no EXIF DateTimeOriginal: the capture time is unknown (was it saved "
                                    "without its metadata?)")
    return local_epoch(moment, legacy.zone)


def camera_files(paths: list[Path]) -> list[Path]:
    """The image files given, folders opened (their .jpg/.csv), in name order within each folder."""
    files: list[Path] = []
    for path in paths:
        if path.is_dir():
            found = sorted(p for p in path.iterdir() if p.suffix.lower() in JPEG + CSV and not p.name.startswith("."))
            if not found:
                raise LegacyFileError(path, "holds no .jpg or .csv camera export")
            files += found
        elif path.exists():
            files.append(path)
        else:
            raise LegacyFileError(path, "does not exist")
    seen: dict[str, Path] = {}
    for path in files:
        if path.suffix.lower() not in JPEG + CSV:
            raise LegacyFileError(path, f"unknown camera export type {path.suffix!r}: .jpg (radiometric) or .csv")
        if path.name in seen:   # both would be copied to camera/<name> in the run folder
            raise LegacyFileError(path, f"has the same name as {seen[path.name]}: give each image once")
        seen[path.name] = path
    if len({p.suffix.lower() in JPEG for p in files}) > 1:
        raise LegacyFileError(files[0].parent, "mixes radiometric JPEGs and CSV exports: import one kind")
    return files


def read_camera(paths: list[Path], legacy: LegacyMap) -> Source:
    """One L1 / A1 / A2 value set per image (tyre_avg_c, tyre_max_c, rim_c), with the image it came from."""
    files = camera_files(paths)
    geometry = TyreGeometry.from_config(legacy.camera)
    cam = legacy.camera
    clock, stats, names = [], [], []
    jpeg = files[0].suffix.lower() in JPEG
    for path in files:   # unreadable files raise CameraFileError / LegacyFileError naming them
        if jpeg:
            clock.append(exif_time(path, legacy))
            images = [(path.name, read_flir_jpeg(path, cam.emissivity, cam.reflected_c).celsius)]
        else:
            export = read_tools_csv(path)
            images = [(f"{path.name}#{n}" if len(export.frames) > 1 else path.name, c) for n, c in export.frames]
        for label, celsius in images:
            try:
                stats.append(tyre_statistics(celsius, geometry, f"{path} ({label})"))
            except ValueError as exc:   # the geometry does not fit the image
                raise LegacyFileError(path, f"{exc}; set [camera] line_l1 / region_a1 / region_a2 in "
                                            "legacy.toml") from None
            names.append(label)
    if jpeg:
        clock_s = np.asarray(clock)
        order = np.argsort(clock_s, kind="stable")
        clock_s, stats, names = clock_s[order], [stats[i] for i in order], [names[i] for i in order]
    else:
        clock_s = np.arange(len(stats)) * cam.interval_s
    values = {key: np.array([s[key] for s in stats]) for key in ("tyre_avg_c", "tyre_max_c", "rim_c")}
    return Source("camera", files, clock_s, values, has_clock=jpeg, extra={"image": names})

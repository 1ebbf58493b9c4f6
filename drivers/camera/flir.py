"""Readers of thermal-camera exports: radiometric FLIR JPEGs and CSV temperature matrices.

`read_flir_jpeg` parses the format itself with NumPy: flyr spends ~55 ms a 640×480 image in
per-pixel Python loops (LIBRARIES.md), which an 8 h simulated test (960 images) cannot afford.
`read_flir_jpeg_flyr` goes through flyr; tests check that the two agree on the same files.
Every malformed or truncated file raises CameraFileError naming the file.
"""

from __future__ import annotations

import io
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from . import fff
from .planck import Radiometry


class CameraFileError(ValueError):
    """An export that cannot be read; the message names the file."""


@dataclass(frozen=True)
class Thermogram:
    """Temperatures (°C) of one image, row-major [y, x], and where they came from."""

    path: Path
    celsius: np.ndarray
    radiometry: Radiometry | None = None
    meta: dict[str, float] = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, int]:
        return self.celsius.shape  # type: ignore[return-value]


def _fail(path: Path, why: str) -> CameraFileError:
    return CameraFileError(f"{path}: {why}")


def flir_segments(data: bytes, path: Path) -> bytes:
    """The FFF container, reassembled from the JPEG's APP1 "FLIR" chunks in order."""
    if data[:2] != b"\xff\xd8":
        raise _fail(path, "not a JPEG (no start-of-image marker)")
    chunks: dict[int, bytes] = {}
    last: int | None = None
    pos = 2
    while pos + 4 <= len(data):
        if data[pos] != 0xFF:
            raise _fail(path, f"corrupt JPEG: no segment marker at byte {pos}")
        marker = data[pos + 1]
        if marker == 0xD9 or marker == 0xDA:  # end of image / start of scan: no more metadata
            break
        length = int.from_bytes(data[pos + 2:pos + 4], "big")
        end = pos + 2 + length
        if length < 2 or end > len(data):
            raise _fail(path, f"truncated JPEG segment at byte {pos}")
        payload = data[pos + 4:end]
        if marker == 0xE1 and payload[:5] == fff.APP1_MAGIC and len(payload) >= fff.APP1_HEADER.size:
            _, _, number, total = fff.APP1_HEADER.unpack_from(payload)
            if last is not None and total != last:
                raise _fail(path, "inconsistent FLIR chunk count")
            if number in chunks:
                raise _fail(path, f"duplicate FLIR chunk {number}")
            last = total
            chunks[number] = payload[fff.APP1_HEADER.size:]
        pos = end
    if last is None:
        raise _fail(path, "no FLIR radiometric data (APP1 'FLIR' segments): not a radiometric JPEG")
    missing = [n for n in range(last + 1) if n not in chunks]
    if missing:
        raise _fail(path, f"FLIR chunks {missing} of 0..{last} are missing (truncated file?)")
    return b"".join(chunks[n] for n in range(last + 1))


def fff_records(container: bytes, path: Path) -> dict[int, tuple[int, bytes]]:
    """{record type: (subtype, bytes)} of an FFF container."""
    if len(container) < fff.FFF_HEADER.size or container[:4] != fff.FFF_MAGIC:
        raise _fail(path, "FLIR data does not start with an FFF header")
    _, _, _, dir_offset, count, *_ = fff.FFF_HEADER.unpack_from(container)
    if dir_offset + count * fff.DIR_ENTRY.size > len(container):
        raise _fail(path, "FFF record directory runs past the end of the data (truncated?)")
    records = {}
    for k in range(count):
        rtype, subtype, _, _, offset, length, *_ = fff.DIR_ENTRY.unpack_from(container, dir_offset + k * 32)
        if rtype == 0:
            continue
        if offset + length > len(container):
            raise _fail(path, f"FFF record type 0x{rtype:02x} runs past the end of the data (truncated?)")
        records[rtype] = (subtype, container[offset:offset + length])
    for needed, name in ((fff.RECORD_RAW_DATA, "RawData"), (fff.RECORD_CAMERA_INFO, "CameraInfo")):
        if needed not in records:
            raise _fail(path, f"FFF container has no {name} record")
    return records


def camera_info(record: bytes, path: Path) -> dict[str, float]:
    if len(record) < max(o + struct.calcsize(f) for o, f in fff.CAMERA_INFO.values()):
        raise _fail(path, "CameraInfo record is too short")
    return {name: struct.unpack_from(fmt, record, offset)[0] for name, (offset, fmt) in fff.CAMERA_INFO.items()}


def raw_counts(subtype: int, record: bytes, path: Path) -> np.ndarray:
    if len(record) < fff.RAW_HEADER_SIZE:
        raise _fail(path, "RawData record is too short")
    width = int.from_bytes(record[fff.RAW_WIDTH_AT:fff.RAW_WIDTH_AT + 2], "little")
    height = int.from_bytes(record[fff.RAW_HEIGHT_AT:fff.RAW_HEIGHT_AT + 2], "little")
    body = record[fff.RAW_HEADER_SIZE:]
    if width == 0 or height == 0:
        raise _fail(path, f"RawData has an empty size {width}×{height}")
    if body[:4] == b"\x89PNG":
        try:
            counts = np.asarray(Image.open(io.BytesIO(body)), dtype=np.uint16).byteswap()  # FLIR swaps PNG bytes
        except (OSError, UnidentifiedImageError, ValueError) as exc:
            raise _fail(path, f"RawData PNG is corrupt: {exc}") from None
    else:
        if len(body) < width * height * 2:
            raise _fail(path, f"RawData holds {len(body)} bytes, {width}×{height} pixels need {width * height * 2}")
        dtype = ">u2" if subtype == fff.SUBTYPE_RAW_BE else "<u2"
        counts = np.frombuffer(body, dtype=dtype, count=width * height).reshape(height, width)
    if counts.shape != (height, width):
        raise _fail(path, f"RawData is {counts.shape[1]}×{counts.shape[0]}, its header says {width}×{height}")
    return counts


def read_flir_jpeg(path: str | Path, emissivity: float | None = None,
                   reflected_c: float | None = None) -> Thermogram:
    """Temperatures of a radiometric FLIR JPEG; emissivity and reflected temperature overridable."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise _fail(path, f"cannot be read ({exc.strerror})") from None
    records = fff_records(flir_segments(data, path), path)
    info = camera_info(records[fff.RECORD_CAMERA_INFO][1], path)
    counts = raw_counts(*records[fff.RECORD_RAW_DATA], path)
    radiometry = Radiometry.from_camera_info(info).overridden(emissivity, reflected_c)
    with np.errstate(invalid="ignore", divide="ignore"):
        celsius = radiometry.to_celsius(counts)
    if not np.isfinite(celsius).all():
        raise _fail(path, "raw counts outside the camera's calibration (non-finite temperatures)")
    return Thermogram(path, celsius, radiometry, info)


def read_flir_jpeg_flyr(path: str | Path, emissivity: float | None = None,
                        reflected_c: float | None = None) -> Thermogram:
    """The same through flyr (slower; the reference the fast reader is checked against)."""
    import flyr

    path = Path(path)
    try:
        thermogram = flyr.unpack(str(path))
        if emissivity is not None or reflected_c is not None:
            changes = {}
            if emissivity is not None:
                changes["emissivity"] = emissivity
            if reflected_c is not None:
                changes["reflected_apparent_temperature"] = reflected_c + 273.15
            thermogram = thermogram.adjust_metadata(**changes)
        celsius = np.asarray(thermogram.celsius, dtype=np.float64)
    except Exception as exc:  # flyr raises bare ValueErrors, KeyErrors, struct errors…
        raise _fail(path, f"flyr could not read it: {exc}") from None
    return Thermogram(path, celsius, None, dict(thermogram.metadata))


def read_temperature_csv(path: str | Path) -> Thermogram:
    """A FLIR Tools / ResearchIR CSV export: optional text header lines, then a matrix in °C.

    Cells split on comma, semicolon or tab; with semicolons a decimal comma is accepted.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig", errors="strict")
    except (OSError, UnicodeDecodeError) as exc:
        raise _fail(path, f"cannot be read as text ({exc})") from None
    rows: list[list[float]] = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        separator = ";" if ";" in line else "\t" if "\t" in line else ","
        cells = [c.strip() for c in line.strip().rstrip(separator).split(separator)]
        try:
            values = [float(c.replace(",", ".") if separator != "," else c) for c in cells]
        except ValueError:
            if rows:
                raise _fail(path, f"line {number}: non-numeric cell in the temperature matrix") from None
            continue  # header line before the matrix
        if rows and len(values) != len(rows[0]):
            raise _fail(path, f"line {number}: {len(values)} values, the matrix has {len(rows[0])} columns")
        rows.append(values)
    if not rows:
        raise _fail(path, "no temperature matrix found")
    celsius = np.array(rows)
    if not np.isfinite(celsius).all():
        raise _fail(path, "temperature matrix holds NaN or infinite values")
    return Thermogram(path, celsius)


def read_export(path: str | Path, emissivity: float | None = None, reflected_c: float | None = None) -> Thermogram:
    """Any supported export, by its extension."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".jpg", ".jpeg"):
        return read_flir_jpeg(path, emissivity, reflected_c)
    if suffix == ".csv":
        return read_temperature_csv(path)
    raise _fail(path, f"unsupported export type {suffix!r}: .jpg (radiometric) or .csv")

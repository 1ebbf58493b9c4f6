"""The camera's side: radiometric FLIR JPEGs written as a T640 / FLIR Tools would export them.

Layout from drivers.camera.fff, counts from drivers.camera.planck, so reader and writer share
one definition. Files are written to a temporary name and renamed, so a watcher never sees
half an image.
"""

from __future__ import annotations

import io
import os
import struct
import uuid
from pathlib import Path

import numpy as np
from PIL import Image

from drivers.camera import fff
from drivers.camera.planck import T640, Radiometry

# flyr reads directory entry k at byte 32·k of the container instead of dir_offset + 32·k: with
# the directory at 64 it reaches entry k − 2, so two free entries at the end keep every record
# within its reach while a correct reader simply skips them.
_FREE_ENTRIES = 2


def _raw_record(counts: np.ndarray, raw_format: str) -> tuple[int, bytes]:
    height, width = counts.shape
    header = bytearray(fff.RAW_HEADER_SIZE)
    struct.pack_into("<HHH", header, 0, 2, width, height)
    if raw_format == "png":
        buffer = io.BytesIO()
        Image.fromarray(counts.byteswap().astype(np.uint16)).save(buffer, format="PNG", compress_level=1)
        return fff.SUBTYPE_PNG, bytes(header) + buffer.getvalue()
    if raw_format == "raw":
        return fff.SUBTYPE_RAW_LE, bytes(header) + counts.astype("<u2").tobytes()
    raise ValueError(f"raw_format must be 'png' or 'raw', got {raw_format!r}")


def _camera_info_record(radiometry: Radiometry, counts: np.ndarray) -> bytes:
    record = bytearray(fff.CAMERA_INFO_SIZE)
    values = {name: getattr(radiometry, name) for name in radiometry.__dataclass_fields__}
    values.update(camera_range_min_k=253.15, camera_range_max_k=923.15,
                  raw_min=int(counts.min()), raw_max=int(counts.max()))
    for name, (offset, fmt) in fff.CAMERA_INFO.items():
        value = values[name]
        struct.pack_into(fmt, record, offset, int(value) if fmt[-1] in "iH" else float(value))
    return bytes(record)


def _container(records: list[tuple[int, int, bytes]]) -> bytes:
    count = len(records) + _FREE_ENTRIES
    offset = fff.FFF_HEADER.size + count * fff.DIR_ENTRY.size
    directory, body = bytearray(), bytearray()
    for index, (rtype, subtype, data) in enumerate(records, start=1):
        directory += fff.DIR_ENTRY.pack(rtype, subtype, 100, index, offset + len(body), len(data), 0, 0, 0)
        body += data
    directory += bytes(fff.DIR_ENTRY.size * _FREE_ENTRIES)
    header = fff.FFF_HEADER.pack(fff.FFF_MAGIC, b"rig-daq plc_sim", fff.FFF_VERSION, fff.FFF_HEADER.size,
                                 count, len(records) + 1, 0, bytes(14), bytes(8), 0)
    return header + bytes(directory) + bytes(body)


def _visible_jpeg(celsius: np.ndarray) -> bytes:
    low, high = float(celsius.min()), float(celsius.max())
    grey = np.uint8(np.clip((celsius - low) / max(high - low, 1e-9) * 255.0, 0, 255))
    buffer = io.BytesIO()
    Image.fromarray(grey).save(buffer, format="JPEG", quality=80)
    return buffer.getvalue()


def encode_flir_jpeg(celsius: np.ndarray, radiometry: Radiometry = T640, raw_format: str = "png") -> bytes:
    """JPEG bytes of a radiometric image whose pixels read back as ``celsius``."""
    celsius = np.asarray(celsius, dtype=np.float64)
    if celsius.ndim != 2:
        raise ValueError(f"a thermal image is 2-D, got shape {celsius.shape}")
    counts = np.rint(radiometry.to_counts(celsius))
    if not np.isfinite(counts).all() or counts.min() < 0 or counts.max() > 65535:
        raise ValueError(f"temperatures {celsius.min():.1f}…{celsius.max():.1f} °C are outside the camera's range")
    counts = counts.astype(np.uint16)
    subtype, raw = _raw_record(counts, raw_format)
    container = _container([(fff.RECORD_RAW_DATA, subtype, raw),
                            (fff.RECORD_CAMERA_INFO, 1, _camera_info_record(radiometry, counts))])
    pieces = [container[i:i + fff.APP1_MAX_PAYLOAD] for i in range(0, len(container), fff.APP1_MAX_PAYLOAD)]
    segments = bytearray()
    for number, piece in enumerate(pieces):
        payload = fff.APP1_HEADER.pack(fff.APP1_MAGIC, 1, number, len(pieces) - 1) + piece
        segments += b"\xff\xe1" + (len(payload) + 2).to_bytes(2, "big") + payload
    visible = _visible_jpeg(celsius)
    return visible[:2] + bytes(segments) + visible[2:]


def write_flir_jpeg(path: str | Path, celsius: np.ndarray, radiometry: Radiometry = T640,
                    raw_format: str = "png", keep_fraction: float = 1.0) -> Path:
    """Write atomically (temporary file, then rename) so a folder watcher sees whole files only.
    ``keep_fraction`` < 1 writes only the start of the file: a half-written export (fault)."""
    path = Path(path)
    data = encode_flir_jpeg(celsius, radiometry, raw_format)
    data = data[:int(len(data) * keep_fraction)]
    path.parent.mkdir(parents=True, exist_ok=True)
    # not mkstemp: its 0600 would make the export unlike a camera's; O_EXCL with 0666 gets the umask's
    tmp = path.with_name(f".part-{uuid.uuid4().hex}{path.suffix}")
    with os.fdopen(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666), "wb") as handle:
        handle.write(data)
    os.replace(tmp, path)
    return path

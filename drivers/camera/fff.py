"""Layout of FLIR radiometric JPEGs: APP1 "FLIR" chunks wrapping an FFF container.

The one definition shared by the reader (drivers.camera.flir) and the simulator's writer.
Offsets follow ExifTool's FLIR tag documentation, as flyr reads them:

- APP1 segment payload: b"FLIR\\0", 0x01, chunk number, last chunk number, then FFF bytes.
- FFF header (64 bytes, big-endian): "FFF\\0", creator[16], version, directory offset,
  directory entry count, next free id, swap pattern, spares, reserved, checksum.
- Directory entry (32 bytes, big-endian): type, subtype, version, id, offset, length,
  parent, object number, checksum.
- RawData record (little-endian): byte-order word, width, height at 2 and 4; pixels from 32,
  as raw uint16 (subtype 2 = LE, 1 = BE) or a 16-bit PNG whose samples are byte-swapped.
- CameraInfo record (little-endian float32 unless noted): see CAMERA_INFO.
"""

from __future__ import annotations

import struct

APP1_MAGIC = b"FLIR\x00"
APP1_HEADER = struct.Struct(">5sBBB")         # magic, 0x01, chunk number, last chunk number
APP1_MAX_PAYLOAD = 65533 - APP1_HEADER.size   # a JPEG segment length counts its own 2 bytes

FFF_MAGIC = b"FFF\x00"
FFF_HEADER = struct.Struct(">4s16sIIIIH14s8sI")   # 64 bytes
DIR_ENTRY = struct.Struct(">HHIIIIIII")           # 32 bytes
FFF_VERSION = 100

RECORD_RAW_DATA = 0x01
RECORD_CAMERA_INFO = 0x20
SUBTYPE_RAW_BE, SUBTYPE_RAW_LE, SUBTYPE_PNG = 1, 2, 3

RAW_HEADER_SIZE = 32
RAW_WIDTH_AT, RAW_HEIGHT_AT = 2, 4

CAMERA_INFO_SIZE = 1024
# name: (offset, struct format) within the CameraInfo record; temperatures in kelvin.
CAMERA_INFO = {
    "emissivity": (32, "<f"),
    "object_distance_m": (36, "<f"),
    "reflected_k": (40, "<f"),
    "atmosphere_k": (44, "<f"),
    "ir_window_k": (48, "<f"),
    "ir_window_transmission": (52, "<f"),
    "relative_humidity": (60, "<f"),
    "planck_r1": (88, "<f"),
    "planck_b": (92, "<f"),
    "planck_f": (96, "<f"),
    "atmospheric_alpha1": (112, "<f"),
    "atmospheric_alpha2": (116, "<f"),
    "atmospheric_beta1": (120, "<f"),
    "atmospheric_beta2": (124, "<f"),
    "atmospheric_x": (128, "<f"),
    "camera_range_max_k": (132, "<f"),
    "camera_range_min_k": (136, "<f"),
    "planck_o": (776, "<i"),
    "planck_r2": (780, "<f"),
    "raw_min": (784, "<H"),
    "raw_max": (786, "<H"),
}

"""FLIR Tools CSV exports: a header block (``File:``, ``Parameters:`` with the emissivity and the other
object parameters) and one temperature matrix per frame, each opened by a ``Frame N`` cell.

The layout is FLIR Tools' own; no library reads it, so it is parsed here (NumPy for the matrix).
A file without a header block is a bare matrix (flir.read_temperature_csv).
"""

from __future__ import annotations

import io
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .flir import CameraFileError, read_temperature_csv

_FRAME = re.compile(r"^\s*Frame\s+(\d+)\s*$")
_NUMBER = re.compile(r"[-+]?\d+(?:[.,]\d+)?")


@dataclass(frozen=True)
class ToolsExport:
    """The frames of one export, in file order, and its header (text values as written, and the
    numbers found in them: ``emissivity``, ``reflected_c``…)."""

    path: Path
    frames: list[tuple[int, np.ndarray]]   # (frame number, °C [y, x])
    header: dict[str, str]
    parameters: dict[str, float]


_PARAMETER_NAMES = {"emissivity": "emissivity", "refl. temp.": "reflected_c", "distance": "distance_m",
                    "relative humidity": "humidity_pct", "atmospheric temp.": "atmosphere_c",
                    "external optics temp.": "optics_c", "external optics transmission": "optics_transmission"}


def _separator(line: str) -> str:
    return ";" if ";" in line else "\t" if "\t" in line else ","


def read_tools_csv(path: str | Path) -> ToolsExport:
    """Every frame of a FLIR Tools CSV export (a bare matrix is one frame, number 1)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig", errors="strict")
    except (OSError, UnicodeDecodeError) as exc:
        raise CameraFileError(f"{path}: cannot be read as text ({exc})") from None
    lines = text.splitlines()
    starts = [(n, int(m.group(1))) for n, line in enumerate(lines)
              if (m := _FRAME.match(line.split(_separator(line), 1)[0]))]
    if not starts:
        if lines and lines[0].startswith("File:"):
            raise CameraFileError(f"{path}: a FLIR Tools header but no 'Frame N' line: the export is cut off "
                                  "before its first frame")
        thermogram = read_temperature_csv(path)
        return ToolsExport(path, [(1, thermogram.celsius)], {}, {})
    header, parameters, in_parameters = {}, {}, False
    for line in lines[:starts[0][0]]:
        cells = [c.strip() for c in line.split(_separator(line))]
        if cells[0] == "Parameters:":
            in_parameters, cells = True, cells[1:]
        elif cells[0]:
            in_parameters = False
            header[cells[0].rstrip(":")] = ",".join(cells[1:]).strip(",")
            continue
        else:
            cells = cells[1:]
        if in_parameters and len(cells) >= 2 and cells[0]:
            key = cells[0].rstrip(":")
            header[key] = cells[1]
            number = _NUMBER.search(cells[1])
            if key.lower() in _PARAMETER_NAMES and number:
                parameters[_PARAMETER_NAMES[key.lower()]] = float(number.group().replace(",", "."))
    frames = []
    ends = [n for n, _ in starts[1:]] + [len(lines)]
    for (begin, number), end in zip(starts, ends, strict=True):
        block = [line for line in lines[begin:end] if line.strip()]
        sep = _separator(block[0])
        body = "\n".join(line.split(sep, 1)[1] if sep in line else "" for line in block)
        if sep == ";":
            body = body.replace(",", ".")
        try:
            celsius = np.loadtxt(io.StringIO(body), delimiter=sep, ndmin=2)
        except ValueError as exc:
            line = begin + 1 + _bad_row(block, sep)
            raise CameraFileError(f"{path}: line {line}: frame {number} is not a full temperature matrix "
                                  f"({exc}); truncated file?") from None
        if frames and celsius.shape != frames[0][1].shape:
            raise CameraFileError(f"{path}: line {begin + 1}: frame {number} is {celsius.shape[1]}×{celsius.shape[0]}, "
                                  f"frame {frames[0][0]} {frames[0][1].shape[1]}×{frames[0][1].shape[0]}")
        if not np.isfinite(celsius).all():
            raise CameraFileError(f"{path}: frame {number} holds NaN or infinite values")
        frames.append((number, celsius))
    return ToolsExport(path, frames, header, parameters)


def _bad_row(block: list[str], sep: str) -> int:
    """Index in ``block`` of the first row whose cell count differs from the first row's."""
    width = block[0].count(sep)
    for i, line in enumerate(block):
        if line.count(sep) != width:
            return i
    return len(block) - 1

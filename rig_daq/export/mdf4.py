"""ASAM MDF 4.10 through asammdf: one channel group per stream on its own time base (t_s), every
channel with its unit and description from the schema, the header from run.json, run.json and
events.csv attached (asammdf writes no MDF event blocks), zipped data blocks."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from rig_daq.record import RUN_JSON, RunRecord
from rig_daq.schema import FILES, Column, RunMeta

from .common import write_into_place

# `utc` is left out of every group: the header's start time plus the time base is the same clock
NOT_CHANNELS = ("t_s", "utc")
CAMERA_TOOLS = {"tyre_avg_c": "L1", "tyre_max_c": "A1", "rim_c": "A2"}   # the FLIR measurement tools


def _samples(values: Any, column: Column) -> np.ndarray:
    if column.dtype == "float64":
        return np.asarray(values, dtype=np.float64)
    if column.dtype == "int64":
        return np.asarray(values.fillna(0), dtype=np.int64)
    if column.dtype == "bool":
        return np.asarray(values.fillna(False).astype(bool), dtype=np.uint8)
    return np.array([b"" if v is None or v != v else str(v).encode() for v in values], dtype=bytes)


def _comment(column: Column) -> str:
    tool = CAMERA_TOOLS.get(column.name)
    return f"{column.description} ({tool}); from {column.origin}" if tool else \
        f"{column.description}; from {column.origin}"


def header_fields(meta: RunMeta) -> dict[str, str]:
    """The MDF header's author, subject and project, from run.json."""
    power = meta.setpoints.braking_power_w
    return {"author": meta.operator or (meta.started_by.name if meta.started_by else ""),
            "subject": f"{meta.wheel} at {power:g} W" if isinstance(power, int | float) else meta.wheel,
            "project": meta.rig}


def write_mdf4(record: RunRecord, out: Path, **_: Any) -> Path:
    from asammdf import MDF, Signal  # the export's dependency, imported when asked for

    mdf = MDF(version="4.10")
    for name, described in FILES.items():
        frame = record.stream(name)
        t = frame["t_s"].to_numpy(dtype=np.float64)
        signals = []
        for column in described.columns:
            if column.name in NOT_CHANNELS or column.name not in frame:
                continue
            extra = {"encoding": "utf-8"} if column.dtype == "string" else {}
            signals.append(Signal(_samples(frame[column.name], column), t, name=column.name, unit=column.unit,
                                  comment=_comment(column), **extra))
        if signals and len(t):
            mdf.append(signals, acq_name=name.removesuffix(".csv"), comment=f"{name}: {described.description}")
    # the comment first: MDF4 keeps author, subject and project in the header comment's XML
    meta = record.meta
    mdf.header.comment = f"rig-daq run {meta.id}: {meta.outcome}" + \
        (f" ({meta.abort_reason})" if meta.abort_reason else "")
    for key, value in header_fields(meta).items():
        setattr(mdf.header, key, value)
    if meta.started_utc:
        mdf.header.start_time = datetime.fromisoformat(meta.started_utc.replace("Z", "+00:00"))
    for attached, mime in ((RUN_JSON, "application/json"), ("events.csv", "text/csv")):
        mdf.attach((record.path / attached).read_bytes(), file_name=attached, embedded=True, compression=True,
                   mime=mime)

    def save(tmp: Path) -> None:
        mdf.save(tmp, overwrite=True, compression=2)   # 2: transposed and deflated data blocks
        mdf.close()

    return write_into_place(out, save)


def channel_units() -> dict[str, str]:
    """Each exported channel's unit by name (the tests' and the bench's reference)."""
    return {c.name: c.unit for f in FILES.values() for c in f.columns if c.name not in NOT_CHANNELS}



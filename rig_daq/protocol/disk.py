"""What a test writes to the data disk, measured from its first rows, and the reserve it holds
back so that the records of a safe stop still fit when the disk fills."""

from __future__ import annotations

from pathlib import Path

from rig_daq.runfolder import MB, RUN_JSON, RunFolder, free_bytes

__all__ = ["MB", "RESERVE_MARGIN_BYTES", "free_bytes", "reserve_bytes", "write_rate_bytes_per_s"]
RESERVE_MARGIN_BYTES = 64 * 1024


def write_rate_bytes_per_s(folder: RunFolder, elapsed_s: float, image: Path | None,
                           image_interval_s: float) -> float:
    """Bytes a second at the rates seen so far: each CSV's bytes per row × its rows a second, and
    one camera image per interval at this one's size. A hard link to the export is counted too:
    the folder's copy is what stays once the camera's folder is cleared, and `du` counts it."""
    rate = 0.0
    for log in folder.logs.values():
        if log.rows:
            rate += log.bytes_per_row() * log.rows / max(elapsed_s, 1e-9)
    if image is not None and image.exists():
        rate += image.stat().st_size / image_interval_s
    return rate


def reserve_bytes(folder: RunFolder, rate_bytes_per_s: float, safe_stop_s: float) -> int:
    """The final records: a safe stop at full rates, run.json twice (it is replaced), a margin."""
    meta = (folder.path / RUN_JSON).stat().st_size
    return int(rate_bytes_per_s * safe_stop_s + 2 * meta + RESERVE_MARGIN_BYTES)


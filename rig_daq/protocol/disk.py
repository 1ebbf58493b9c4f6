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



LOOK_EVERY_S = 60.0   # test time between two looks at the disk for the warning


class DiskWatch:
    """Once a run, a warning when the data disk will not hold the rest of the test at the rates seen so
    far (another writer filled it since the checks): in events.csv and the test's status (`disk_low`,
    which `[notify]` tells). The disk monitor still stops the test at the reserve; this says so first."""

    def __init__(self, folder: RunFolder, reserve_mb: float, end_t_s: float, image_interval_s: float,
                 started_t_s: float) -> None:
        self.folder, self.reserve_bytes, self.end_t_s = folder, reserve_mb * MB, end_t_s
        self.interval_s, self.started_t_s = image_interval_s, started_t_s
        self.looked_t_s = started_t_s
        self.low: dict | None = None

    def __call__(self, t_s: float, image: Path | None) -> dict | None:
        """The warning, the first time the rest of the test does not fit (None otherwise)."""
        if self.low is not None or t_s - self.looked_t_s < LOOK_EVERY_S - 1e-9:
            return None
        self.looked_t_s = t_s
        rate = write_rate_bytes_per_s(self.folder, max(t_s - self.started_t_s, 1.0), image, self.interval_s)
        left_s = max(self.end_t_s - t_s, 0.0)
        free = free_bytes(self.folder.path)
        needed = rate * left_s + self.reserve_bytes
        if free >= needed or rate <= 0:
            return None
        fills_in_s = max(free - self.reserve_bytes, 0.0) / rate
        self.low = {"t_s": round(t_s, 1), "free_mb": round(free / MB, 2), "needed_mb": round(needed / MB, 2),
                    "rate_kb_s": round(rate / 1e3, 2), "fills_in_s": round(fills_in_s), "left_s": round(left_s)}
        self.folder.event(t_s, "warning", f"data disk low: {free / MB:.1f} MB free at {self.folder.path.parent}, the "
                                          f"rest of the test writes about {needed / MB:.1f} MB ({rate / 1e3:.1f} kB/s "
                                          f"for {left_s / 3600:.2f} h): it fills in about {fills_in_s / 60:.0f} min "
                                          "and the test then stops; make room on the disk")
        return self.low

"""Watches the camera's export folder: each new, complete export once, in order.

A file counts as complete when a JPEG ends with its end-of-image marker, or when any file's
size and modification time are unchanged since the previous poll (FLIR Tools writes in place).
A malformed file becomes an Export with its error, and the watcher goes on. From `begin(epoch)`
on, an export taken more than one interval before that moment (capture.py: EXIF, else mtime) is
another test's: left in the folder, listed in ``before_start``, not returned. The folder is listed
again only when its mtime changed, or while it holds a hidden file (an export being written).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from drivers.clock import REAL_CLOCK, Clock
from drivers.config import CameraConfig

from .capture import captured_epoch
from .flir import CameraFileError, Thermogram, read_export


@dataclass(frozen=True)
class Export:
    path: Path
    t_s: float
    thermogram: Thermogram | None
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.thermogram is not None


def _complete_jpeg(path: Path, size: int) -> bool:
    if size < 4:
        return False
    with path.open("rb") as handle:
        handle.seek(-2, 2)
        return handle.read(2) == b"\xff\xd9"


class ExportWatcher:
    def __init__(self, config: CameraConfig | None = None, clock: Clock = REAL_CLOCK,
                 directory: str | Path | None = None) -> None:
        self.config = config or CameraConfig()
        self.directory = Path(directory if directory is not None else self.config.export_dir)
        self._directory = str(self.directory)
        self.clock = clock
        self._done: set[str] = set()
        self._pending: dict[str, tuple[int, int]] = {}
        self.started_at = clock.now()
        self.last_export_at: float | None = None     # the last export that arrived, readable or not
        self.last_readable_at: float | None = None   # the last one that could be read
        self.errors = 0
        self._listed_mtime_ns: int | None = None
        self.since_epoch: float | None = None
        self.before_start: list[Path] = []           # exports left alone: taken before the test began

    def begin(self, epoch: float) -> None:
        """From now on, exports taken more than an interval before ``epoch`` (s since 1970) are not this test's."""
        self.since_epoch = epoch
        self._listed_mtime_ns = None   # list the folder again

    def _before_start(self, path: Path) -> bool:
        if self.since_epoch is None:
            return False
        try:
            return captured_epoch(path) < self.since_epoch - self.config.interval_s
        except OSError:
            return False

    def silent_for_s(self) -> float:
        """Seconds since the last readable export (since the watcher started, before the first):
        a camera that only sends corrupt files is as silent as one that sends nothing."""
        return self.clock.now() - (self.last_readable_at if self.last_readable_at is not None else self.started_at)

    def stalled(self, intervals: float = 2.0) -> bool:
        """True when nothing readable arrived for more than ``intervals`` export intervals."""
        return self.silent_for_s() > intervals * self.config.interval_s

    def _ready(self, path: Path) -> bool:
        try:
            stat = path.stat()
        except FileNotFoundError:
            return False
        signature = (stat.st_size, stat.st_mtime_ns)
        if path.suffix.lower() in (".jpg", ".jpeg") and _complete_jpeg(path, stat.st_size):
            return True
        previous = self._pending.get(path.name)
        self._pending[path.name] = signature
        return previous == signature and stat.st_size > 0

    def poll(self) -> list[Export]:
        """New complete exports since the last poll, oldest first."""
        try:
            mtime = os.stat(self._directory).st_mtime_ns   # os.stat of a str: a third of Path.stat's time
        except OSError:
            return []
        if mtime == self._listed_mtime_ns and not self._pending:
            return []  # nothing created or renamed since the last listing (an 8 h run lists 960 files)
        listed = [p for p in self.directory.glob(self.config.pattern) if p.name not in self._done]
        candidates = [p for p in listed if not p.name.startswith(".")]
        # a hidden file is an export being written (a temporary name, then a rename): its rename may
        # leave the folder's mtime as it is now (timestamps are coarse, ~4 ms), so list again next poll
        self._listed_mtime_ns = None if len(candidates) < len(listed) else mtime
        candidates.sort(key=lambda p: (p.stat().st_mtime_ns, p.name))
        out = []
        for path in candidates:
            if not self._ready(path):
                continue
            self._done.add(path.name)
            self._pending.pop(path.name, None)
            if self._before_start(path):
                self.before_start.append(path)
                continue
            now = self.clock.now()
            self.last_export_at = now
            try:
                thermogram = read_export(path, self.config.emissivity, self.config.reflected_c)
            except CameraFileError as exc:
                self.errors += 1
                out.append(Export(path, now, None, str(exc)))
                continue
            self.last_readable_at = now
            out.append(Export(path, now, thermogram))
        return out

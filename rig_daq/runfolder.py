"""The run folder written: run.json, one CSV per source, events, and the camera images ingested (its
reader is `rig_daq.record`).

Rows are written by column name, go to the OS every second of the run and are fsync'd at most
once a second of wall time, so a crash loses at most about the last second and every file stays
readable by pandas. `run.reserve` holds disk space back for the final records of a safe stop.
A lock file holds the service's pid while a run is live: a folder whose run.json still says
"running" but whose lock is stale is an interrupted run, and is marked so on the next start.
"""

from __future__ import annotations

import contextlib
import json
import math
import operator
import os
import shutil
import stat
import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from rig_daq.record import RUN_JSON, read_meta
from rig_daq.schema import FILES, RunMeta

COLUMNS = {name: f.names for name, f in FILES.items()}   # each CSV's columns (rig_daq.schema)
LOCK, RESERVE = "run.lock", "run.reserve"
MB = 1e6


def free_bytes(path: Path) -> int:
    """Free space on the disk holding ``path``."""
    return shutil.disk_usage(path).free


_TEXT_CELLS: dict[str, str] = {}   # short texts seen before ("ok", phase names): quoted once


def _cell(value: Any) -> str:
    if type(value) is float:   # the common case first: this runs ~3 million times in an 8 h test
        return "" if value != value else f"{value:.4f}"
    if type(value) is str and value in _TEXT_CELLS:
        return _TEXT_CELLS[value]
    if value is None:
        return ""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.4f}"
    text = str(value)
    cell = '"' + text.replace('"', '""') + '"' if any(c in text for c in ',"\n') else text
    if type(value) is str and len(text) <= 16 and len(_TEXT_CELLS) < 256:
        _TEXT_CELLS[text] = cell
    return cell


class DiskError(OSError):
    """A run-folder file could not be written (disk full or unwritable)."""


class CsvLog:
    """One CSV file, t_s first. Rows are given by column name and kept until `flush` writes them
    with one os.write; a failed write is cut back to the last whole row, so the file stays readable."""

    def __init__(self, path: Path, columns: tuple[str, ...]) -> None:
        self.path = path
        self.columns = columns
        getter = operator.itemgetter(*columns[2:])
        self._values = getter if len(columns) > 3 else (lambda row: (getter(row),))
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        self._size = os.fstat(self._fd).st_size   # bytes of whole rows on disk
        self._pending: list[str] = [] if self._size else [",".join(columns) + "\n"]
        self.rows = 0
        self._unsynced = False

    def write_row(self, t_s: float, utc: str, row: dict[str, Any]) -> None:
        """A row of ``t_s`` (ms resolution), the UTC time, then ``row``'s values by column name
        (KeyError names a missing one; keys that are not columns are left out)."""
        values = self._values(row)
        self._pending.append(f"{t_s:.3f},{utc},{','.join(map(_cell, values))}\n")
        self.rows += 1

    def bytes_per_row(self) -> float:
        """Mean size of a row so far (the header not counted)."""
        header = len(",".join(self.columns)) + 1
        pending = sum(map(len, self._pending))
        return max(self._size + pending - header, 0) / self.rows if self.rows else 0.0

    def flush(self, sync: bool) -> None:
        """To the OS (and to disk if ``sync``) the rows written since the last flush; DiskError keeps them."""
        if self._pending:
            data = "".join(self._pending).encode()
            try:
                written = 0
                while written < len(data):
                    written += os.write(self._fd, data[written:])
            except OSError as exc:
                try:
                    os.ftruncate(self._fd, self._size)   # no half row is left behind
                except OSError:
                    pass
                raise DiskError(exc.errno, f"cannot write {self.path.name}: {exc.strerror}") from exc
            self._size += len(data)
            self._pending.clear()
            self._unsynced = True
        if sync and self._unsynced:
            os.fsync(self._fd)
            self._unsynced = False

    def close(self) -> None:
        if self._fd >= 0:
            try:
                self.flush(sync=True)
            finally:
                os.close(self._fd)
                self._fd = -1


def umask() -> int:
    """This process's umask. Linux says it in /proc; elsewhere reading it means setting it, for an
    instant, process-wide (for every thread)."""
    try:
        return int(next(line.split()[1] for line in Path("/proc/self/status").read_text().splitlines()
                        if line.startswith("Umask:")), 8)
    except (OSError, StopIteration, ValueError):
        mask = os.umask(0o022)
        os.umask(mask)
        return mask


def file_mode() -> int:
    """The permissions of every file in a run folder: what this process's umask gives a new file
    (0644 under umask 022; 0640 under the systemd unit's UMask=0027, for the rig-daq group)."""
    return 0o666 & ~umask()


OURS = ".rig-daq-written"   # the mark a folder that rig-daq writes whole carries: only such a folder is replaced


class NotOurs(FileExistsError):
    """Something in a writer's way that rig-daq did not write: it is left as it is."""


def replace_atomically(path: Path, write: Callable[[Path], object], folder: bool = False) -> None:
    """``write`` a file (``folder``: a folder, which gets the mark OURS) under a hidden name beside
    ``path``, then rename it into place: a reader sees the old one or the new one, never part of one;
    nothing is left when ``write`` fails. What is in the way is replaced only when it is what we write:
    a regular file for a file, a folder with the mark for a folder; anything else (a folder of a
    lab's, a link) raises NotOurs and is left untouched. The hidden name keeps ``path``'s suffix."""
    path = Path(path)
    _check_in_the_way(path, folder)
    tmp = path.with_name(f".{path.name}.{os.getpid()}-{time.monotonic_ns()}.tmp{path.suffix}")
    try:
        write(tmp)
        if folder:
            (tmp / OURS).write_text("written by rig-daq: replaced whole when written again\n")
        _check_in_the_way(path, folder)   # again, just before: nothing came in its way meanwhile
        if folder and path.is_dir():
            shutil.rmtree(path)
        os.replace(tmp, path)
    except BaseException:
        if tmp.is_dir() and not tmp.is_symlink():
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):   # no folder to make it in: nothing was made either
                tmp.unlink(missing_ok=True)
        raise


def _check_in_the_way(path: Path, folder: bool) -> None:
    if path.is_symlink():
        raise NotOurs(f"{path} is a link: rig-daq does not replace it; nothing was written")
    if not path.exists():
        return
    if folder and not (path.is_dir() and (path / OURS).is_file()):
        what = "a folder rig-daq did not write" if path.is_dir() else "not a folder rig-daq wrote"
        raise NotOurs(f"{path} is {what}: it is left as it is; nothing was written")
    if not folder and not path.is_file():
        raise NotOurs(f"{path} is a folder: rig-daq does not replace it with a file; nothing was written")


def write_json(path: Path, data: dict[str, Any]) -> None:
    replace_atomically(path, lambda tmp: tmp.write_text(json.dumps(data, indent=2) + "\n"))


def write_meta(folder: Path, meta: RunMeta) -> None:
    """``folder``'s run.json, replaced atomically: every writer of run.json comes through a RunMeta."""
    write_json(Path(folder) / RUN_JSON, meta.as_json())


def utc_iso(moment: datetime) -> str:
    return moment.strftime("%Y-%m-%dT%H:%M:%S.") + f"{moment.microsecond // 1000:03d}Z"


class RunFolder:
    """Files of one run; `t_s` is seconds since the start on the run's clock.

    A write that fails (disk full) is recorded in `write_error`, the space held back in
    `run.reserve` is given up so the final records fit, and the write is tried again once.
    """

    def __init__(self, path: Path, meta: RunMeta) -> None:
        self.path = path
        self.record = meta
        self.started = datetime.now(UTC)
        self._epoch = self.started.timestamp()
        self._utc_second, self._utc_prefix = None, ""
        self.write_error: str | None = None
        self.on_event: Callable[[float, str, str], None] | None = None   # events.csv lines, also told live
        path.mkdir(parents=True, exist_ok=False)
        (path / "camera").mkdir()
        (path / LOCK).write_text(str(os.getpid()))
        self.save(started_utc=utc_iso(self.started), ended_utc=None, outcome="running", abort_reason=None,
                  abort_t_s=None)
        self.logs = {name: CsvLog(path / name, cols) for name, cols in COLUMNS.items()}
        self._synced_at = time.monotonic()

    @classmethod
    def create(cls, data_dir: str | Path, meta: RunMeta) -> RunFolder:
        return cls(Path(data_dir) / meta.id, meta)

    @property
    def meta(self) -> dict[str, Any]:
        """run.json as it stands (a copy: change it with `save`)."""
        return self.record.as_json()

    def utc(self, t_s: float) -> str:
        """ISO UTC with milliseconds of run time t_s; the seconds part is formatted once a second."""
        epoch = self._epoch + t_s
        whole = math.floor(epoch)
        millis = min(int((epoch - whole) * 1000 + 0.5), 999)
        if whole != self._utc_second:
            self._utc_second = whole
            self._utc_prefix = time.strftime("%Y-%m-%dT%H:%M:%S.", time.gmtime(whole))
        return f"{self._utc_prefix}{millis:03d}Z"

    def row(self, name: str, t_s: float, values: dict[str, Any]) -> None:
        self.logs[name].write_row(t_s, self.utc(t_s), values)

    def event(self, t_s: float, kind: str, message: str) -> None:
        self.row("events.csv", t_s, {"kind": kind, "message": message})
        if self.on_event is not None:
            self.on_event(t_s, kind, message)

    # -- the disk ---------------------------------------------------------------------------
    def reserve(self, size_bytes: int) -> None:
        """Hold ``size_bytes`` of the disk for the final records (released when the disk fills)."""
        path = self.path / RESERVE
        with path.open("wb") as handle:
            try:
                os.posix_fallocate(handle.fileno(), 0, max(size_bytes, 1))
            except (AttributeError, OSError):   # no fallocate (Windows, some file systems): write it out
                handle.truncate(0)
                handle.write(bytes(max(size_bytes, 1)))

    def release_reserve(self) -> bool:
        """Give the space held back to the final records; False when there was none (or the disk is read-only)."""
        try:
            (self.path / RESERVE).unlink()
            return True
        except OSError:
            return False

    def _guarded(self, what: Callable[[], None], essential: bool = True) -> None:
        """Do a write; when it fails, record why, and for the records themselves (not images)
        give up the reserve and try once more."""
        try:
            what()
        except OSError as exc:
            if self.write_error is None:
                self.write_error = f"cannot write to {self.path}: {exc.strerror or exc}"
            if not essential or not self.release_reserve():
                raise
            what()   # the reserve made room for it

    def ingest_image(self, source: Path) -> str:
        """Keep a copy of a camera export in the run folder (hard link when the disk allows and the
        export's permissions are the folder's: `file_mode`); its name in the folder, or "" when
        the disk had no room for it."""
        target = self.path / "camera" / source.name
        mode = file_mode()

        def keep() -> None:
            if stat.S_IMODE(source.stat().st_mode) == mode:
                try:
                    os.link(source, target)
                    return
                except FileExistsError:
                    return
                except OSError:
                    pass   # another disk, or links not allowed: a copy
            shutil.copy2(source, target)
            os.chmod(target, mode)

        try:
            self._guarded(keep, essential=False)
        except OSError:   # the disk is full: the statistics are still logged, without the image
            try:
                target.unlink(missing_ok=True)
            except OSError:
                pass
            return ""
        return f"camera/{source.name}"

    def flush(self) -> None:
        now = time.monotonic()
        sync = now - self._synced_at >= 1.0
        for log in self.logs.values():
            try:
                self._guarded(lambda log=log: log.flush(sync))
            except OSError:
                pass   # write_error says so; the rows stay pending and are tried again next second
        if sync:
            self._synced_at = now

    def save(self, **changes: Any) -> None:
        """Change run.json's keys (KeyError for a key RunMeta lacks) and write it."""
        self.record.change(**changes)
        try:
            self._guarded(lambda: write_meta(self.path, self.record))
        except OSError:
            pass

    def finish(self, outcome: str, reason: str | None = None, t_s: float | None = None) -> dict[str, Any]:
        for log in self.logs.values():
            try:
                self._guarded(log.close)
            except OSError:
                pass
        self.release_reserve()
        self.save(outcome=outcome, abort_reason=reason, abort_t_s=None if t_s is None else round(t_s, 3),
                  ended_utc=utc_iso(datetime.now(UTC)))
        try:
            (self.path / LOCK).unlink(missing_ok=True)
        except OSError:   # a read-only disk: the next start finds the run "running" and marks it interrupted
            pass
        return self.meta


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _lock_pid(folder: Path) -> int | None:
    try:
        return int((folder / LOCK).read_text().strip())
    except (OSError, ValueError):
        return None


def active_run(data_dir: str | Path) -> tuple[RunMeta, int] | None:
    """The run a live process is executing in ``data_dir``, if any, and that process's pid."""
    for folder in sorted(Path(data_dir).glob("*/")):
        pid = _lock_pid(folder)
        if pid is not None and _alive(pid):
            meta = read_meta(folder)
            if meta is not None and meta.outcome == "running":
                return meta, pid
    return None


def recover_interrupted(data_dir: str | Path) -> list[RunMeta]:
    """Mark runs left "running" by a process that is gone as "interrupted"; returns them."""
    found = []
    for folder in sorted(Path(data_dir).glob("*/")):
        meta = read_meta(folder)
        if meta is None or meta.outcome != "running":
            continue
        pid = _lock_pid(folder)
        if pid is not None and _alive(pid):
            continue
        last_t = _last_t_s(folder / "plc.csv")
        ended = datetime.fromtimestamp(max(p.stat().st_mtime for p in folder.iterdir()), UTC)
        meta.change(outcome="interrupted", ended_utc=utc_iso(ended), abort_t_s=last_t,
                    abort_reason="the service stopped during the run (crash, kill or power cut); "
                                 f"data up to t_s={last_t} is on disk")
        write_meta(folder, meta)
        (folder / LOCK).unlink(missing_ok=True)
        found.append(meta)
    return found


def _last_t_s(csv_path: Path) -> float | None:
    try:
        with csv_path.open("rb") as handle:
            handle.seek(0, os.SEEK_END)
            handle.seek(max(0, handle.tell() - 4096))
            tail = handle.read().decode("utf-8", "replace")
    except OSError:
        return None
    lines = tail.split("\n")[:-1]  # a cut-off last line (no newline) does not count
    for line in reversed(lines):
        try:
            return float(line.split(",", 1)[0])
        except ValueError:
            continue
    return None

"""A store is a folder of run folders by rig: `STORE/rig=<name>/<run id>/`. A finished run is
published by copying it under a hidden name beside its place and renaming it into place, so a
reader never sees half a run and several rigs can publish at once without a lock server (a rename
is atomic on one file system; the loser of a race finds the run there and compares). Publishing
the same run twice is a no-op; a different run under the same id is refused, naming both checksums.

A rig PC's data folder (`DIR/<run id>/`) is a store too, for queries. A store that cannot be
reached never fails a test: `settle` records "not published: …" and `sync` publishes later.
"""

from __future__ import annotations

import logging
import os
import shutil
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pyarrow.parquet as pq

from rig_daq.record import RUN_JSON, RUN_ROW, RunNotReadable, RunRecord, fresh_twin, read_csv, read_meta
from rig_daq.runfolder import COLUMNS, LOCK, RESERVE, CsvLog
from rig_daq.schema import FILES

from .twins import StoreError, checksum, twin_problems, write_twins

_LEFT_OUT = (LOCK, RESERVE)
LOG = logging.getLogger("rig_daq.store")


@dataclass(frozen=True)
class Published:
    run_id: str
    rig: str
    path: Path
    copied: bool          # False: it was there already (the same run)


def rig_folder(root: Path, rig: str) -> Path:
    return Path(root) / f"rig={rig}"


def _stored_checksum(folder: Path) -> str | None:
    try:
        return str(pq.read_table(folder / RUN_ROW, columns=["checksum"]).column("checksum")[0].as_py())
    except (OSError, ValueError, IndexError):
        return None


def ensure_twins(folder: Path) -> None:
    """The run's Parquet twins, made now unless the run row and every twin are as new as the CSVs and
    sound (twins.twin_problems); StoreError when even the new ones are not: nothing broken is published."""
    if (folder / RUN_ROW).exists() and all(fresh_twin(folder, name) for name in FILES) \
            and not twin_problems(folder):
        return
    write_twins(folder)
    problems = twin_problems(folder)
    if problems:
        raise StoreError(f"{folder}: not published, its Parquet files are not sound: {'; '.join(problems)}")


def publish(folder: Path, root: Path) -> Published:
    """Copy a finished run into the store ``root``; StoreError for a different run under its id,
    OSError when the store cannot be written (nothing half-published is left in sight)."""
    folder, root = Path(folder), Path(root)
    ensure_twins(folder)
    record = RunRecord(folder)
    rig, run_id = record.rig, record.id
    if not root.is_dir():
        raise FileNotFoundError(f"the store {root} does not exist (or its share is not mounted)")
    place = rig_folder(root, rig)
    target = place / run_id
    mine = checksum(folder)
    if target.exists():
        return _already(target, mine, rig, run_id)
    place.mkdir(exist_ok=True)
    hidden = place / f".{run_id}.{uuid.uuid4().hex[:8]}.partial"
    try:
        shutil.copytree(folder, hidden, ignore=lambda _, names: [n for n in names if n in _LEFT_OUT or
                                                                 n == RUN_ROW])
        shutil.copy2(folder / RUN_ROW, hidden / RUN_ROW)   # the run row last: a run is in once it is there
        try:
            os.rename(hidden, target)
        except OSError:
            if target.exists():   # another publisher won the race
                return _already(target, mine, rig, run_id)
            raise
    finally:
        if hidden.exists():
            shutil.rmtree(hidden, ignore_errors=True)
    return Published(run_id, rig, target, True)


def _already(target: Path, mine: str, rig: str, run_id: str) -> Published:
    theirs = _stored_checksum(target)
    if theirs != mine:
        raise StoreError(f"the store already holds a different run {run_id} of rig {rig} at {target} (its "
                         f"checksum {theirs}, this one's {mine}); not published")
    return Published(run_id, rig, target, False)


LAYOUTS = ("*", "rig=*/*")   # a rig PC's data folder (DIR/<run id>); the lab's store (STORE/rig=<name>/<run id>)


def run_folders(root: Path, holding: str) -> list[Path]:
    """The folders of either layout below ``root`` that hold the file ``holding``, hidden ones (a copy
    in progress) left out."""
    root = Path(root)
    found = (p.parent for layout in LAYOUTS for p in root.glob(f"{layout}/{holding}"))
    return sorted(f for f in found if not any(part.startswith(".") for part in f.relative_to(root).parts))


def finished_runs(data_dir: Path) -> list[Path]:
    """The run folders of a data folder or a store that have ended (not running)."""
    return [p for p in run_folders(data_dir, RUN_JSON) if (meta := read_meta(p)) is not None and
            meta.outcome != "running"]


def settle(folder: Path, root: Path | None, note: Callable[[str, str], None] | None = None) -> str | None:
    """What every finished run goes through: its twins, then (with a store) its publication. Never
    raises: a failure is returned in words. A store out of reach is also told to ``note(kind,
    message)`` (events.csv); twins that cannot be made (a full disk) only to the log, since writing
    more to that disk could cost the run's own records."""
    try:
        write_twins(folder)
    except (StoreError, RunNotReadable, OSError) as exc:   # derived files only: the run's record is whole without them
        message = (f"no Parquet twins for {folder.name} ({exc}); not published; `rig-daq store rebuild "
                   f"{folder.parent}` makes them when there is room")
        LOG.warning(message)
        return message
    if root is None:
        return None
    try:
        publish(folder, root)
    except (StoreError, RunNotReadable, OSError) as exc:
        message = f"not published: {exc}; `rig-daq store sync` publishes it when the store is back"
        LOG.warning(message)
        if note is not None:
            try:
                note("warning", message)
            except (StoreError, OSError) as noted:   # the run's own files are whole: the log says it
                LOG.warning(f"{folder.name}: could not add that to events.csv ({noted})")
        return message
    return None   # published: the store's copy is the record of it (a note now would make the two differ)


def note_in_events(folder: Path) -> Callable[[str, str], None]:
    """A ``note`` that appends to a finished run's events.csv, at its last event's time, and makes
    the twins anew so they stay equal to the CSVs."""
    def note(kind: str, message: str) -> None:
        path = folder / "events.csv"
        last = read_csv(folder, "events.csv", ("t_s", "utc")).tail(1)
        t_s, utc = (float(last["t_s"].iloc[0]), str(last["utc"].iloc[0])) if len(last) else (0.0, "")
        log = CsvLog(path, COLUMNS["events.csv"])
        try:
            log.write_row(t_s, utc, {"kind": kind, "message": message})
        finally:
            log.close()
        if (folder / RUN_ROW).exists():
            write_twins(folder)
    return note


def sync(data_dir: Path, root: Path, say: Callable[[str], None] | None = None) -> tuple[list[Published], list[str]]:
    """Publish every finished run of ``data_dir`` the store lacks; the published, and the problems in words."""
    done, problems = [], []
    for folder in finished_runs(data_dir):
        try:
            result = publish(folder, root)
        except (StoreError, RunNotReadable, OSError) as exc:
            problems.append(f"{folder.name}: {exc}")
            continue
        if result.copied:
            done.append(result)
            if say is not None:
                say(f"published {result.run_id} to {result.path}")
    return done, problems


def rebuild(data_dir: Path, say: Callable[[str], None] | None = None) -> tuple[int, list[str]]:
    """Every finished run's twins made anew; how many, and the problems in words."""
    count, problems = 0, []
    for folder in finished_runs(data_dir):
        try:
            write_twins(folder)
            count += 1
            if say is not None:
                say(f"rebuilt {folder}")
        except (StoreError, RunNotReadable, OSError) as exc:
            problems.append(str(exc))
    return count, problems

"""The run folder as one zip archive (its images optional), and as Parquet: one file per stream,
the store's twins (rig_daq.store.twins), checked equal to the CSVs as they are written."""

from __future__ import annotations

import os
import stat
import zipfile
from pathlib import Path
from typing import Any

from rig_daq.record import RUN_ROW, RunRecord, twin_name
from rig_daq.runfolder import LOCK, RESERVE
from rig_daq.schema import FILES
from rig_daq.store.twins import write_twin

from .common import write_into_place

CAMERA = "camera"


def archived(folder: Path, images: bool = True) -> list[Path]:
    """The record's files: the CSVs, run.json, run.log and (``images``) the camera exports; not the
    lock, the reserve, hidden files in the making or the derived Parquet twins. Regular files inside
    the folder only: a link (to a users file, to another folder) is never followed nor taken."""
    derived = {twin_name(n) for n in FILES} | {RUN_ROW}
    files = []
    for top, dirs, names in os.walk(folder, followlinks=False):
        dirs[:] = sorted(d for d in dirs if not d.startswith(".") and not os.path.islink(os.path.join(top, d)))
        for name in names:
            path = Path(top, name)
            relative = path.relative_to(folder)
            if name.startswith(".") or not stat.S_ISREG(path.lstat().st_mode):
                continue
            if name in (LOCK, RESERVE) or (relative.parts[0] == CAMERA and not images) or str(relative) in derived:
                continue
            files.append(path)
    return sorted(files)


def write_csv_zip(record: RunRecord, out: Path, images: bool = True, **_: Any) -> Path:
    """A zip whose one top folder is the run's id, deflated (camera JPEGs stored: they do not shrink)."""
    folder = record.path
    top = folder.resolve().name   # the folder's own name: run.json's id is the user's word, not a path

    def write(tmp: Path) -> None:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED, compresslevel=6) as archive:
            for path in archived(folder, images):
                relative = path.relative_to(folder)
                kind = zipfile.ZIP_STORED if path.suffix.lower() in (".jpg", ".jpeg", ".png") else zipfile.ZIP_DEFLATED
                archive.write(path, f"{top}/{relative.as_posix()}", compress_type=kind)

    return write_into_place(out, write)


def write_parquet(record: RunRecord, out: Path, **_: Any) -> Path:
    """A folder ``out`` of plc.parquet, thermocouples.parquet, …, each read back equal to its CSV, run.json's
    key fields in each file's metadata. No run.json beside them: the folder is not a run folder, and
    nothing that lists runs takes it for one."""
    def write(tmp: Path) -> None:
        tmp.mkdir()
        for name in FILES:
            write_twin(record.csv(name), name, record.rig, record.id, record.meta, tmp / twin_name(name))

    return write_into_place(out, write, folder=True)

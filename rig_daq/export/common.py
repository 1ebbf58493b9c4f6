"""The finished-run check every export and the report make, and the write-then-rename that leaves
nothing half-written."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from rig_daq.record import NotARunFolder, RunRecord
from rig_daq.runfolder import NotOurs, replace_atomically


class ExportError(ValueError):
    """A run folder that cannot be exported as it is; the message names the file or the reason."""


def finished_run(folder: str | Path) -> RunRecord:
    """The record of a finished run folder with every file of the schema; else the error of
    `RunRecord.finished` (running, incomplete) or NotARunFolder."""
    folder = Path(folder)
    if not folder.is_dir():
        raise NotARunFolder(folder, "", "is not a folder")
    return RunRecord(folder).finished()


def write_into_place(out: Path, write: Callable[[Path], Any], folder: bool = False) -> Path:
    """``write`` ``out`` whole or not at all (runfolder.replace_atomically, which replaces nothing it
    did not write); a failure to write says which path and that nothing was written."""
    out = Path(out)
    try:
        replace_atomically(out, write, folder=folder)
    except NotOurs as exc:
        raise ExportError(str(exc)) from None
    except OSError as exc:
        raise OSError(exc.errno, f"cannot write {out}: {exc.strerror or exc}; nothing was written") from exc
    return out


def export_target(run_dir: Path, out: Path | None, suffix: str, force: bool = False) -> Path:
    """Where an export or report of ``run_dir`` goes, by the rules of `--out`: none, the current folder;
    an existing folder, inside it as ``<run folder's name><suffix>``; else the path itself, whose
    folder must exist. Refused (ExportError): a path inside the run folder, and one that exists
    unless ``force`` (even then, only what rig-daq wrote is replaced)."""
    run_dir = Path(run_dir).resolve()
    name = run_dir.name + suffix
    target = Path(name) if out is None else Path(out)
    if target.is_dir() and not target.is_symlink():
        target = target / name
    if not target.parent.is_dir():
        raise ExportError(f"{target.parent} is not a folder: make it first (nothing was written)")
    resolved = target.parent.resolve() / target.name
    if resolved == run_dir or run_dir in resolved.parents:
        raise ExportError(f"{target} is inside the run folder {run_dir}: write the export elsewhere "
                          "(the run folder holds the record only)")
    if (target.exists() or target.is_symlink()) and not force:
        raise ExportError(f"{target} exists: choose another --out, or --force to replace it")
    return target

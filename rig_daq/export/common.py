"""The finished-run check every export and the report make, and the write-then-rename that leaves
nothing half-written."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from rig_daq.runfolder import RUN_JSON, read_run, replace_atomically
from rig_daq.schema import FILES


class ExportError(ValueError):
    """A run folder that cannot be exported as it is; the message names the file or the reason."""


def finished_run(folder: str | Path) -> dict[str, Any]:
    """run.json of a finished run folder with every file of the schema; ExportError names what is not."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ExportError(f"{folder} is not a folder")
    if not (folder / RUN_JSON).is_file():
        raise ExportError(f"{folder / RUN_JSON} is missing: not a run folder")
    meta = read_run(folder)
    if meta is None:
        raise ExportError(f"{folder / RUN_JSON} cannot be read as JSON")
    if meta.get("outcome") == "running":
        raise ExportError(f"{folder}: run {meta.get('id')} is still running; exports and reports read finished runs")
    for name in FILES:
        if not (folder / name).is_file():
            raise ExportError(f"{folder / name} is missing: a run folder has every one of {', '.join(FILES)}")
    return meta


def write_into_place(out: Path, write: Callable[[Path], Any]) -> Path:
    """``write`` ``out`` whole or not at all (runfolder.replace_atomically); a failure to write says
    which path and that nothing was written."""
    out = Path(out)
    try:
        replace_atomically(out, write)
    except OSError as exc:
        raise OSError(exc.errno, f"cannot write {out}: {exc.strerror or exc}; nothing was written") from exc
    return out

"""The finished-run check every export and the report make, and the write-then-rename that leaves
nothing half-written."""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rig_daq.runfolder import RUN_JSON, read_run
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
    """``write`` a file or a folder under a hidden name beside ``out``, then rename it to ``out``: a
    failed write (disk full, no permission) leaves nothing behind, and an older ``out`` is replaced
    only by a whole new one."""
    out = Path(out)
    tmp = out.with_name(f".{out.name}.partial{out.suffix}")
    try:
        write(tmp)
        if out.is_dir() and not out.is_symlink():
            shutil.rmtree(out)
        os.replace(tmp, out)
    except BaseException as exc:
        if tmp.is_dir():
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):   # no folder to make it in: nothing was made either
                tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError) and not isinstance(exc, ExportError):
            raise OSError(exc.errno, f"cannot write {out}: {exc.strerror or exc}; nothing was written") from exc
        raise
    return out

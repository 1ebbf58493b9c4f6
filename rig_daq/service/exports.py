"""A run's export or report made for one download: written to a temporary folder, answered as a
file, and removed when the answer has gone out."""

from __future__ import annotations

import re
import shutil
import tempfile
import zipfile
from collections.abc import Iterable
from pathlib import Path

from fastapi import HTTPException
from fastapi.responses import FileResponse
from starlette.background import BackgroundTask

from rig_daq.export.common import ExportError
from rig_daq.export.formats import export
from rig_daq.record import RunNotReadable, RunRecord, RunStillRunning

MEDIA = {"mdf4": ("application/octet-stream", ".mf4"), "csv-zip": ("application/zip", ".zip"),
         "parquet": ("application/zip", "-parquet.zip"), "report": ("application/pdf", "-report.pdf")}


def without_paths(text: str, folders: Iterable[Path]) -> str:
    """``text`` without the server's own folders: what is inside them by its path from there, each
    folder itself by its name (no answer names a path of the server's)."""
    for folder in folders:
        for form in dict.fromkeys((str(Path(folder).resolve()), str(folder))):
            # a whole path only: a folder given as "runs" leaves "POST /runs" and "dry-runs" as they are
            text = re.sub(rf"(?<![\w./-]){re.escape(form)}/", "", text)
            text = re.sub(rf"(?<![\w./-]){re.escape(form)}(?![\w.-])", f"<{Path(folder).name}>", text)
    return text


def made_for_download(folder: Path | None, run_id: str, fmt: str, images: bool = True) -> FileResponse:
    """404 for no such run, 409 for one still running, 422 for a folder that is not whole."""
    if folder is None or RunRecord.find(folder) is None:
        raise HTTPException(404, f"no run {run_id!r}")
    media, suffix = MEDIA[fmt]
    work = Path(tempfile.mkdtemp(prefix="rig-daq-export-"))
    name = folder.name + suffix
    try:
        if fmt == "report":
            from rig_daq.export.report import write_report

            path = write_report(folder, work / name)
        elif fmt == "parquet":   # a folder of files: one zip over HTTP
            parts = export(folder, fmt, work / folder.name)
            path = work / name
            with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as archive:   # zstd inside: stored, not deflated
                for part in sorted(p for p in parts.iterdir() if not p.name.startswith(".")):   # not the mark
                    archive.write(part, f"{folder.name}/{part.name}")
        else:
            path = export(folder, fmt, work / name, images=images)
    except ExportError as exc:
        shutil.rmtree(work, ignore_errors=True)
        raise HTTPException(422, without_paths(str(exc), [folder.parent])) from None
    except RunNotReadable as exc:   # running (409), or a file missing or damaged (422): named by the run's folder
        shutil.rmtree(work, ignore_errors=True)
        raise HTTPException(409 if isinstance(exc, RunStillRunning) else 422, exc.short) from None
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    return FileResponse(path, media_type=media, filename=name,
                        background=BackgroundTask(shutil.rmtree, work, ignore_errors=True))

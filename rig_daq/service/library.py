"""The service's library of run folders: this rig's data folder and the lab's store, each run found
by its id (never a path outside them), its files, its plot series (kept for finished runs), the runs
left "running" by a process that is gone, and publishing to the store."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

from rig_daq.live_history import from_run_folder
from rig_daq.plan.file import publish_plans
from rig_daq.record import read_meta
from rig_daq.runfolder import LOCK, RESERVE, recover_interrupted
from rig_daq.schema import RunMeta
from rig_daq.store import note_in_events, settle, sync

MAX_NAME_BYTES = 255   # the longest file name Linux and Windows allow: a longer run id is no run
SERIES_KEPT = 16       # finished runs' plot series kept (each a few hundred kB)


def run_json(folder: Path) -> dict[str, Any] | None:
    """run.json as the service answers it (older versions filled in), or None for no run folder."""
    meta = read_meta(folder)
    return None if meta is None else meta.as_json()


class RunLibrary:
    def __init__(self, data_dir: str | Path, store: Path | None) -> None:
        self.data_dir, self.store = Path(data_dir), store
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self.sync_problems: list[str] = []
        self._sync_lock = threading.Lock()
        self._series: dict[tuple[str, int], dict[str, Any]] = {}

    def folder(self, run_id: str) -> Path | None:
        """The folder of run ``run_id``: in this rig's data folder, else in the lab's store
        (STORE/rig=<name>/<id>; ``RIG/ID`` names the rig where two have the same id). None if neither has it."""
        if not run_id or run_id.startswith(".") or any(c in run_id for c in "*?[]\\\0") or run_id.count("/") > 1:
            return None
        rig, _, name = run_id.rpartition("/")
        if len(name.encode("utf-8", "replace")) > MAX_NAME_BYTES or len(rig) > MAX_NAME_BYTES:
            return None   # no file system has such a name: no such run (not the OS's "File name too long")
        try:
            if not rig and (self.data_dir / name).is_dir():
                return self.data_dir / name
            if self.store is None or not name or name.startswith(".") or rig.startswith("."):
                return None
            found = sorted(p for p in self.store.glob(f"rig={rig or '*'}/{name}") if p.is_dir())
        except (OSError, ValueError):   # a name the file system refuses (a lone surrogate, …): no such run
            return None
        return found[0] if found else None

    def _run_folder(self, run_id: str) -> Path | None:
        """The folder of run ``run_id`` when it holds a readable run.json."""
        folder = self.folder(run_id)
        return None if folder is None or read_meta(folder) is None else folder

    def run(self, run_id: str) -> dict[str, Any] | None:
        """run.json of run ``run_id``, or None."""
        folder = self.folder(run_id)
        return None if folder is None else run_json(folder)

    def runs(self) -> list[dict[str, Any]]:
        """run.json of every run in this rig's data folder."""
        found = (run_json(folder) for folder in sorted(self.data_dir.glob("*/")))
        return [r for r in found if r is not None and r.get("id")]

    def file(self, run_id: str, name: str) -> Path | None:
        """A file inside the run folder, never outside it."""
        folder = self._run_folder(run_id)
        if folder is None:
            return None
        folder = folder.resolve()
        try:
            path = (folder / name).resolve()
            if folder not in path.parents or not path.is_file():
                return None
        except (OSError, ValueError):   # too long a name, a NUL: not a file of the run
            return None
        return path

    def files(self, run_id: str) -> list[dict[str, Any]] | None:
        """Every file of a run (camera exports included), with its size; None when there is no such run."""
        folder = self._run_folder(run_id)
        if folder is None:
            return None
        return [{"name": p.relative_to(folder).as_posix(), "bytes": p.stat().st_size}
                for p in sorted(folder.rglob("*"))
                if p.is_file() and not p.is_symlink() and p.name not in (LOCK, RESERVE)]

    def series(self, run_id: str, points: int, meta: dict[str, Any]) -> dict[str, Any]:
        """A run's plot series from its files, thinned to ``points`` (a finished run's is kept)."""
        key = (run_id, points)
        if key in self._series:
            return self._series[key]
        view = {"run": meta, **from_run_folder(self.folder(run_id), points)}
        if meta.get("outcome") != "running":
            if len(self._series) > SERIES_KEPT:
                self._series.clear()
            self._series[key] = view
        return view

    def mark_interrupted(self) -> list[RunMeta]:
        """Runs left "running" by a process that is gone: marked interrupted, and settled."""
        runs = recover_interrupted(self.data_dir)
        for run in runs:
            settle(self.data_dir / run.id, None, note_in_events(self.data_dir / run.id))
        return runs

    def sync_store(self) -> None:
        """Publish every finished run the store lacks (at start and after each run); problems kept for /health."""
        if self.store is None:
            return
        with self._sync_lock:
            try:
                _, self.sync_problems = sync(self.data_dir, self.store)
                self.sync_problems += publish_plans(self.data_dir, self.store)   # the plans go with the runs
            except OSError as exc:
                self.sync_problems = [f"the store {self.store}: {exc}"]

    def catalog_roots(self) -> list[Path]:
        """What the catalog reads: the data folder, and the lab's store when there is one."""
        return [self.data_dir] + ([self.store] if self.store is not None and self.store.is_dir() else [])

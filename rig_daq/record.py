"""Reading a run folder: `RunRecord`, the one reader that export, the store, the analysis, live
history, the service and the CLI share. The writer is `rig_daq.runfolder`.

A record's `meta` is run.json typed (`RunMeta`); `finished()` says, by its error's class, why a run
cannot be read whole yet (running, incomplete, damaged); `stream()` gives one CSV's columns from its
fresh Parquet twin when there is one, else from the CSV, checked and in time order; `figures()` are
the run's key figures, as the store's run row holds them.
"""

from __future__ import annotations

import io
import json
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rig_daq.schema import FILES, RunMeta

if TYPE_CHECKING:
    import pandas as pd

RUN_JSON, RUN_ROW = "run.json", "run.parquet"   # run.parquet: the run's key figures, written last


class RunNotReadable(ValueError):
    """A run folder that cannot be read as asked; the message names the file, ``short`` the same with
    the run folder's name for its path (no answer of the service names a path of the server's)."""

    def __init__(self, folder: Path, name: str, detail: str) -> None:
        where = Path(folder) / name if name else Path(folder)
        super().__init__(f"{where}: {detail}")
        self.short = f"{Path(folder).name}{'/' + name if name else ''}: {detail}"


class NotARunFolder(RunNotReadable):
    """No readable run.json: not a run folder."""


class RunStillRunning(RunNotReadable):
    """The run is live: its files are still being written."""


class RunIncomplete(RunNotReadable):
    """A file of the schema is missing."""


class RunFolderError(RunNotReadable):
    """A file of the folder that cannot be read as the schema describes it (damaged)."""



class PartialRowWarning(UserWarning):
    """A CSV's last row was cut (the run's process died mid-write): it is left out."""


def twin_name(csv: str) -> str:
    """The Parquet twin of a run-folder CSV."""
    return csv.removesuffix(".csv") + ".parquet"


def _as_new(path: Path, *sources: Path) -> bool:
    mtime = path.stat().st_mtime_ns
    return all(not s.exists() or mtime >= s.stat().st_mtime_ns for s in sources)


def fresh_twin(folder: Path, csv: str) -> Path | None:
    """The twin of ``csv`` when it is as new as the CSV (or the CSV is gone, as in a store that keeps
    Parquet only); None when it must be made anew."""
    twin = Path(folder) / twin_name(csv)
    return twin if twin.exists() and _as_new(twin, Path(folder) / csv) else None


def fresh_run_row(folder: Path) -> dict[str, Any] | None:
    """run.parquet's row when it is as new as run.json and every CSV, else None."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    folder = Path(folder)
    path = folder / RUN_ROW
    if not path.exists() or not _as_new(path, folder / RUN_JSON, *(folder / n for n in FILES)):
        return None
    try:
        (row,) = pq.read_table(path).to_pylist()
    except (OSError, ValueError, pa.ArrowException):
        return None
    return row


def read_meta(folder: Path) -> RunMeta | None:
    """run.json of ``folder`` typed, or None when there is none to read."""
    try:
        data = json.loads((Path(folder) / RUN_JSON).read_text())
        return RunMeta.from_json(data) if isinstance(data, dict) else None
    except (OSError, ValueError, TypeError):
        return None


class RunRecord:
    """One run folder, read. NotARunFolder when it has no readable run.json."""

    def __init__(self, folder: str | Path, meta: RunMeta | None = None) -> None:
        self.path = Path(folder)
        meta = meta or read_meta(self.path)
        if meta is None:
            what = "is missing" if not (self.path / RUN_JSON).is_file() else "cannot be read as run.json"
            raise NotARunFolder(self.path, RUN_JSON, f"{what}: not a run folder")
        self.meta = meta

    @classmethod
    def find(cls, folder: str | Path) -> RunRecord | None:
        """The record, or None for a folder that is not a run's."""
        meta = read_meta(Path(folder))
        return None if meta is None else cls(folder, meta)

    @property
    def id(self) -> str:
        return self.meta.id or self.path.name

    @property
    def rig(self) -> str:
        return self.meta.rig or "unnamed"

    @property
    def running(self) -> bool:
        return self.meta.outcome == "running"

    def finished(self) -> RunRecord:
        """This record when the run is over and every file of the schema is there; else RunStillRunning
        or RunIncomplete (a damaged file is a RunFolderError when it is read)."""
        if self.running:
            raise RunStillRunning(self.path, "", f"run {self.id} is still running; exports, reports and the "
                                                 "store read finished runs")
        for name in FILES:
            if not (self.path / name).is_file():
                raise RunIncomplete(self.path, name, f"missing: a run folder has every one of {', '.join(FILES)}")
        return self

    def csv(self, name: str, columns: Sequence[str] | None = None) -> pd.DataFrame:
        """The CSV ``name`` as written (row order kept): `read_csv`."""
        return read_csv(self.path, name, columns)

    def stream(self, name: str, columns: Sequence[str] | None = None) -> pd.DataFrame:
        """``columns`` of stream ``name`` in time order: from its Parquet twin when it is as new as the CSV
        (a store's runs always have one), else from the CSV. A file not written yet is FileNotFoundError."""
        import pandas as pd

        twin = fresh_twin(self.path, name)
        if twin is not None:
            import pyarrow as pa
            import pyarrow.parquet as pq

            wanted = list(FILES[name].names if columns is None else columns)
            for column in wanted:
                FILES[name].column(column)   # KeyError names a column the schema lacks, as read_csv does
            try:
                present = set(pq.ParquetFile(twin).schema_arrow.names)   # an older twin: a column it lacks is empty
                frame = pd.read_parquet(twin, columns=[c for c in wanted if c in present]).reindex(columns=wanted)
            except (OSError, ValueError, pa.ArrowException) as exc:
                raise RunFolderError(self.path, twin.name, f"unreadable ({exc}); `rig-daq store rebuild` makes "
                                                           "it anew from the CSV") from None
        else:
            frame = read_csv(self.path, name, columns)
        # a stable sort: rows of one t_s keep the order they were written in (the twins are in it already)
        return frame if frame["t_s"].is_monotonic_increasing else \
            frame.sort_values("t_s", kind="stable", ignore_index=True)

    def figures(self) -> dict[str, Any]:
        """The run's key figures (the store's run row): from run.parquet when it is fresh, else worked
        out from the files (the same function makes both)."""
        from rig_daq.figures import run_row

        row = fresh_run_row(self.path)
        if row is not None:
            return row
        frames = {name: self.stream(name) for name in FILES}
        return run_row(self.meta, frames, "")


def read_csv(folder: Path, name: str, columns: Sequence[str] | None = None) -> pd.DataFrame:
    """A run-folder CSV as the schema describes it: ``columns`` (all the file has if None), numbers as
    float64. A column the schema lacks is a KeyError; one the file lacks (an older folder) is empty.

    Every reader of a run folder's CSVs comes through here, so each checks it the same way: text that
    is not UTF-8, a header that is cut or names a column the schema lacks, a row with too many fields
    or a value that is not its column's type raise RunFolderError naming the file and where; a last row
    cut mid-write is left out with a PartialRowWarning, never read as a row of NaN."""
    import pandas as pd  # the readers' dependency, not the writer's

    folder = Path(folder)
    described = FILES[name]
    wanted = described.names if columns is None else tuple(columns)
    for column in wanted:
        described.column(column)   # KeyError names it
    data = _checked_csv(folder, name, described.names)
    whole = data[:data.rfind(b"\n") + 1]   # a last row cut mid-write is not parsed at all
    if len(whole) < len(data):
        warnings.warn(f"{folder / name}: its last row was cut mid-write (the process died?) and is left out",
                      PartialRowWarning, stacklevel=2)
    numbers = {c.name: "float64" for c in described.columns if c.dtype == "float64" and c.name in wanted}
    try:
        frame = pd.read_csv(io.BytesIO(whole), usecols=lambda c: c in wanted, dtype=numbers)
    except pd.errors.ParserError as exc:
        raise RunFolderError(folder, name, f"damaged: {exc}") from None
    except ValueError as exc:   # a value that is not a number in a number's column: say which column
        raise RunFolderError(folder, name, _bad_column(whole, numbers) or str(exc)) from None
    return frame.reindex(columns=[c for c in wanted if columns is not None or c in frame.columns])


def _checked_csv(folder: Path, name: str, known: Sequence[str]) -> bytes:
    """The file's bytes, checked as text and its header against the schema. The whole file is decoded
    (about 10 ms for an 8 h test's 25 MB) so that a reader of a few columns refuses the same file as a
    reader of all of them. FileNotFoundError as it is: a file not written yet."""
    path = folder / name
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise RunFolderError(folder, name, f"cannot be read: {exc.strerror or exc}") from None
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise RunFolderError(folder, name, f"not UTF-8 text (line {line}: {exc.reason})") from None
    header, newline, _ = data.partition(b"\n")
    if not newline:
        raise RunFolderError(folder, name, "its header is cut (no whole first line): not a run folder's CSV "
                                           "as written")
    columns = header.decode("utf-8").rstrip("\r").split(",")
    if columns[:1] != ["t_s"]:
        raise RunFolderError(folder, name, f"its header starts with {columns[0]!r}, not t_s")
    unknown = [c for c in columns if c not in known]
    if unknown:
        raise RunFolderError(folder, name, f"its header names column {unknown[0]!r}, which the schema of {name} "
                                           "does not have (a damaged header?)")
    return data


def _bad_column(data: bytes, numbers: dict[str, str]) -> str | None:
    import pandas as pd

    frame = pd.read_csv(io.BytesIO(data), usecols=lambda c: c in numbers, dtype=str)
    for column in (c for c in numbers if c in frame.columns):
        values = frame[column].dropna()
        bad = values[pd.to_numeric(values, errors="coerce").isna()]
        if len(bad):
            return f"column {column} has {bad.iloc[0]!r} at data row {int(bad.index[0]) + 1}: not a number"
    return None

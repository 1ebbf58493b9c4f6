"""Every run's row (`run.parquet`) held in memory between catalog queries of one process (the
service's): a page of the Runs view reads the rows of thousands of runs, and only the files that
are new or changed since the last query are read again (by DuckDB, all in one go). A file's stamp
is its size and mtime; a run published again gets a new one."""

from __future__ import annotations

import threading
from pathlib import Path

import duckdb
import pyarrow as pa
import pyarrow.compute as pc

_LOCK = threading.Lock()
_HELD: dict[tuple[str, ...], tuple[dict[str, tuple[int, int]], pa.Table]] = {}
_KEPT = 8   # sets of stores held at once (a service asks for one)


def _stamp(path: str) -> tuple[int, int] | None:
    try:
        status = Path(path).stat()
    except OSError:
        return None
    return status.st_size, status.st_mtime_ns


def _read(files: list[str]) -> pa.Table:
    with duckdb.connect(config={"autoinstall_known_extensions": False, "autoload_known_extensions": False}) as con:
        return con.sql("SELECT * FROM read_parquet(?, union_by_name = true, filename = true, "
                       "hive_partitioning = false)", params=[files]).to_arrow_table()


def run_rows(key: tuple[str, ...], files: list[str]) -> pa.Table:
    """The rows of ``files`` (run.parquet paths) with a ``filename`` column, as of now. ``key`` names
    the stores they were listed from. duckdb.Error when a file cannot be read."""
    stamps = {f: _stamp(f) for f in files}
    with _LOCK:
        held_stamps, held = _HELD.get(key, ({}, None))
    same = [f for f in files if stamps[f] is not None and held_stamps.get(f) == stamps[f]]
    fresh = [f for f in files if f not in set(same) and stamps[f] is not None]
    if held is not None and not fresh and len(same) == len(held_stamps):
        return held                                            # nothing changed: the table as it was
    parts = [held.filter(pc.is_in(held["filename"], pa.array(same, pa.string())))] if held is not None and same \
        else []
    if fresh:
        parts.append(_read(fresh))
    table = pa.concat_tables(parts, promote_options="permissive").combine_chunks() if parts else pa.table({})
    with _LOCK:
        if len(_HELD) >= _KEPT and key not in _HELD:
            _HELD.pop(next(iter(_HELD)))
        _HELD[key] = ({f: stamps[f] for f in same + fresh}, table)
    return table

"""One store for every test of every rig: Parquet twins of each run's CSVs (`twins`), run folders
published by rig (`publish`), and SQL over all of them through DuckDB (`catalog`)."""

from .publish import Published, ensure_twins, finished_runs, note_in_events, publish, rebuild, settle, sync
from .twins import RUN_ROW, StoreError, checksum, twin_name, write_twins

__all__ = ["RUN_ROW", "Published", "StoreError", "checksum", "ensure_twins", "finished_runs", "note_in_events",
           "publish", "rebuild", "settle", "sync", "twin_name", "write_twins"]

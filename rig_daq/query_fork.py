"""What the query workers' fork server imports before it forks them (rig_daq.store.query_pool).

A worker forked from a server that has imported DuckDB, pyarrow and the catalog starts in milliseconds,
not the ~1 s of CPU a fresh interpreter spends on those imports. A fork copies only the forking thread,
so the server must have one: pyarrow's jemalloc, pandas' numexpr and numpy's OpenBLAS each start threads
at import unless told otherwise here, before they are imported (only this server's environment and its
workers' change: DuckDB, which the workers query with, starts its threads per connection, in the worker).
Here, not in rig_daq.store, whose package imports pyarrow before any of its modules runs. Nothing else
imports this module: it exists to be the fork server's first import.
"""

import os

ONE_THREAD = {"JE_ARROW_MALLOC_CONF": "background_thread:false", "NUMEXPR_MAX_THREADS": "1",
              "OPENBLAS_NUM_THREADS": "1"}
os.environ.update(ONE_THREAD)

import duckdb  # noqa: E402,F401
import pyarrow  # noqa: E402,F401

import rig_daq.store.catalog  # noqa: E402,F401

"""The fork server's first import (rig_daq.forks): one thread, then the libraries its processes need.

A fork copies only the forking thread, so the server must have one: pyarrow's jemalloc, pandas' numexpr
and numpy's OpenBLAS each start threads at import unless told otherwise, here, before they are imported.
Only the server's environment changes, and what its processes inherit from it (the service's test gets
the service's environment back: rig_daq.service.worker). DuckDB starts its threads per connection, in
the query worker. Not in a package's ``__init__``: rig_daq.store's imports pyarrow before any of its
modules runs. Nothing imports this module: it exists to be the fork server's first import.
"""

import os

ONE_THREAD = {"JE_ARROW_MALLOC_CONF": "background_thread:false", "NUMEXPR_MAX_THREADS": "1",
              "OPENBLAS_NUM_THREADS": "1"}
os.environ.update(ONE_THREAD)

# the catalog's query workers (rig_daq.store.query_pool); the service's test (rig_daq.service.worker),
# with the rig and the protocol it imports when it opens the rig
import duckdb  # noqa: E402,F401
import pyarrow  # noqa: E402,F401

import rig_daq.protocol  # noqa: E402,F401
import rig_daq.rig  # noqa: E402,F401
import rig_daq.service.worker  # noqa: E402,F401
import rig_daq.store.catalog  # noqa: E402,F401

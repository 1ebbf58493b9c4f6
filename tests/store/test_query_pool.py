"""The catalog's query workers are forked from one fork server that has imported their libraries
(rig_daq.forks), which has one thread; where a platform has no fork server, each is spawned."""

import multiprocessing
import os
from pathlib import Path

from rig_daq.forks import PRELOAD
from rig_daq.store.query_pool import QueryPool


def _parent(pid: int) -> int:
    return int(Path(f"/proc/{pid}/status").read_text().split("PPid:")[1].split()[0])


def _answered_by(pool: QueryPool) -> int:
    """The pid of the worker that answered a query (kept idle after it)."""
    assert pool.query("viewer1", [], "SELECT 6 * 7 AS answer").rows == [[42]]
    return pool._idle[-1].process.pid


def test_query_workers_are_forked_from_one_server_with_their_libraries_and_one_thread():
    pool = QueryPool()
    try:
        first = _answered_by(pool)
        server = _parent(first)
        assert server != os.getpid()
        assert len(list(Path(f"/proc/{server}/task").iterdir())) == 1   # a fork copies only the forking thread
        assert PRELOAD in Path(f"/proc/{server}/cmdline").read_text()
        assert "duckdb" in Path(f"/proc/{server}/maps").read_text()      # imported before the fork
        pool._idle.pop().stop()                                          # the next query needs a new worker
        second = _answered_by(pool)
        assert second != first and _parent(second) == server
    finally:
        pool.close()


def test_without_a_fork_server_each_worker_is_spawned(monkeypatch):
    monkeypatch.setattr(multiprocessing, "get_all_start_methods", lambda: ["spawn"])   # as on Windows
    pool = QueryPool()
    try:
        assert _parent(_answered_by(pool)) == os.getpid()
    finally:
        pool.close()

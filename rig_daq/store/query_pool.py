"""The service's catalog queries in processes of their own, so that no query of a user's can take the
memory, the threads or the time that the running test and its abort need.

Each worker caps its own memory: RLIMIT_DATA (which Linux counts over the heap and every private
mapping) at its size once its libraries are loaded plus ``[store] query_memory_mb``. RLIMIT_AS would
also count the address space the libraries only reserve, and failed the first Parquet read. A query
that asks for more fails inside the worker (DuckDB's out-of-memory error) or kills only it; DuckDB's
memory_limit, threads and spill folder are set from the same bounds. At most ``query_workers``
queries run at once and ``queries_per_user`` per user: past that, Busy (the service answers 429 with
Retry-After) rather than a queue that holds threads. A query past its time has its worker killed
(a new one takes the next query).

Processes, not threads, because DuckDB cannot bound everything in process: a vector of 2048 rows of
one-megabyte strings is made whole before its memory limit sees it (4 GB in 6 s, measured). The workers
are forked from the fork server that has imported their libraries (rig_daq.forks); where a platform has
none (Windows), each is spawned, a fresh interpreter.
"""

from __future__ import annotations

import multiprocessing
import shutil
import sys
import tempfile
import threading
from collections import Counter
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from rig_daq import forks
from rig_daq.config import StoreConfig

from .catalog import Catalog, QueryError, QueryLimits, Result
from .twins import StoreError

STARTUP_S = 60.0   # a worker's imports, on a loaded machine


class Busy(RuntimeError):
    """Too many at once (in all or for this user); ``retry_after_s`` says when to ask again."""

    def __init__(self, message: str, retry_after_s: int) -> None:
        super().__init__(message)
        self.retry_after_s = retry_after_s


class Slots:
    """At most ``at_once`` things being done in all and ``per_user`` for each user: ``take`` one now or
    Busy, never a wait (the service's queries, and its exports, reports and comparisons)."""

    def __init__(self, at_once: int, per_user: int, what: str) -> None:
        self.at_once, self.per_user, self.what = at_once, per_user, what
        self._running: Counter[str] = Counter()
        self._lock = threading.Lock()

    @property
    def running(self) -> int:
        return sum(self._running.values())

    def take(self, user: str) -> None:
        with self._lock:
            if self._running[user] >= self.per_user:
                raise Busy(f"{user} has {self._running[user]} {self.what} running (at most {self.per_user} at "
                           "once): ask again when one is done", 2)
            if sum(self._running.values()) >= self.at_once:
                raise Busy(f"{self.at_once} {self.what} are running (the most at once): ask again shortly", 2)
            self._running[user] += 1

    def give_back(self, user: str) -> None:
        with self._lock:
            self._running[user] -= 1

    @contextmanager
    def held(self, user: str) -> Iterator[None]:
        self.take(user)
        try:
            yield
        finally:
            self.give_back(user)


@dataclass(frozen=True)
class PoolLimits:
    """[store]'s query bounds (rig_daq.config.StoreConfig, where their defaults and ranges are)."""

    memory_mb: int
    threads: int
    timeout_s: float
    answer_mb: float
    workers: int
    per_user: int

    @classmethod
    def from_store(cls, store: StoreConfig | None = None) -> PoolLimits:
        store = store or StoreConfig()
        return cls(store.query_memory_mb, store.query_threads, store.query_timeout_s, store.query_answer_mb,
                   store.query_workers, store.queries_per_user)


def _vm_data_bytes() -> int:
    with open("/proc/self/status") as status:
        line = next(line for line in status if line.startswith("VmData:"))
    return int(line.split()[1]) * 1024


def _serve(conn: Connection, limits: PoolLimits, temp_dir: str) -> None:
    """The worker: its memory capped, then one query a message until the pipe closes."""
    import duckdb  # noqa: F401  (the libraries in place before the cap is measured from them)
    import pyarrow  # noqa: F401

    if sys.platform.startswith("linux"):   # elsewhere (a Windows rig PC) DuckDB's own limit alone bounds it
        import resource

        cap = _vm_data_bytes() + limits.memory_mb * 2**20
        resource.setrlimit(resource.RLIMIT_DATA, (cap, cap))
    # DuckDB's own accounting below the cap, so that most queries stop with its words, not ours
    query_limits = QueryLimits(max(limits.memory_mb * 3 // 4, 32), limits.threads, temp_dir,
                               int(limits.answer_mb * 1e6))
    conn.send("ready")   # the query's time counts from here, not from the worker's imports
    while True:
        try:
            roots, sql, params, max_rows = conn.recv()
        except (EOFError, OSError):
            return
        keep = True
        try:
            with Catalog(roots, query_limits) as catalog:   # timed from the service: it kills a worker past it
                answer: Any = catalog.query(sql, params, max_rows=max_rows)
        except (QueryError, StoreError) as exc:
            answer, keep = exc, "out of memory" not in str(exc).lower()
        except (MemoryError, RuntimeError):   # the cap reached outside DuckDB (an allocation, a thread's stack)
            answer, keep = QueryError(f"the query needed more than {limits.memory_mb} MB and was stopped"), False
        try:
            conn.send((answer, keep))
        except MemoryError:
            conn.send((QueryError(f"the answer needed more than {limits.memory_mb} MB and was stopped"), False))
        if not keep:   # a worker that ran out of memory is not trusted with another query
            return


class _Worker:
    def __init__(self, limits: PoolLimits, temp_dir: str) -> None:
        context = forks.context() or multiprocessing.get_context("spawn")
        self.conn, child = context.Pipe()
        self.process = context.Process(target=_serve, args=(child, limits, temp_dir), name="rig-daq-query",
                                       daemon=True)
        self.process.start()
        child.close()
        try:
            ready = self.conn.poll(STARTUP_S) and self.conn.recv() == "ready"
        except (EOFError, OSError):
            ready = False
        if not ready:
            self.stop()
            raise QueryError(f"a query worker did not start within {STARTUP_S:g} s; the query was not run")

    def ask(self, message: tuple, wait_s: float) -> Any:
        """The answer; None when the worker died or did not answer within ``wait_s``."""
        self.conn.send(message)
        try:
            if self.conn.poll(wait_s):
                return self.conn.recv()
        except (EOFError, OSError):
            pass
        return None

    def stop(self) -> None:
        self.conn.close()
        self.process.kill()
        self.process.join(5.0)


@dataclass
class Reservation:
    user: str
    worker: _Worker | None   # an idle worker, or None: one is started for the query


class QueryPool:
    """``query`` runs one SELECT of ``user``'s in a worker; Busy past the bounds, QueryError for a query
    refused, failed, too large or stopped."""

    def __init__(self, limits: PoolLimits | None = None) -> None:
        self.limits = limits = limits or PoolLimits.from_store()
        self.slots = Slots(limits.workers, limits.per_user, "queries")
        self._temp = tempfile.mkdtemp(prefix="rig-daq-queries-")   # DuckDB's spill folder: no store, not cwd
        self._lock = threading.Lock()
        self._idle: list[_Worker] = []
        self._closed = False

    def warm(self) -> None:
        """One worker started ahead (in the background): the first query does not wait for its imports."""
        def start() -> None:
            worker = _Worker(self.limits, self._temp)
            with self._lock:
                if self._closed:
                    worker.stop()
                else:
                    self._idle.append(worker)

        threading.Thread(target=start, name="rig-daq-query-warm", daemon=True).start()

    def reserve(self, user: str) -> Reservation:
        """A place for one query of ``user``'s, now or Busy: taken before the query is handed to a thread,
        so that nothing queues behind the bounds."""
        return Reservation(user, self._take(user))

    def query(self, user: str, roots: Sequence[Path], sql: str, params: Sequence[Any] | None = None,
              max_rows: int | None = None, reservation: Reservation | None = None) -> Result:
        """The query's answer (blocking); its place reserved here unless ``reservation`` holds one."""
        if reservation is None:
            reservation = self.reserve(user)
        worker = reservation.worker
        limits = self.limits
        reply = None
        if worker is None:
            try:
                worker = _Worker(limits, self._temp)
            except BaseException:
                self._give_back(user, None)
                raise
        try:
            reply = worker.ask(([str(r) for r in roots], sql, list(params or []), max_rows), limits.timeout_s)
        finally:
            keep = reply is not None and reply[1]
            if not keep:   # dead, past its time, out of memory or interrupted: never handed a query again
                worker.stop()
            self._give_back(user, worker if keep else None)
        if reply is None:
            raise QueryError(f"the query was stopped: it ran past {limits.timeout_s:g} s or needed more than "
                             f"{limits.memory_mb} MB")
        answer = reply[0]
        if isinstance(answer, QueryError | StoreError):
            raise answer
        return answer

    def _take(self, user: str) -> _Worker | None:
        if self._closed:
            raise Busy("the service is stopping", 5)
        self.slots.take(user)
        with self._lock:
            return self._idle.pop() if self._idle else None   # None: the caller starts one, outside the lock

    def _give_back(self, user: str, worker: _Worker | None) -> None:
        self.slots.give_back(user)
        with self._lock:
            if worker is not None and worker.process.is_alive() and not self._closed:
                self._idle.append(worker)

    def close(self) -> None:
        with self._lock:
            self._closed, idle = True, list(self._idle)
            self._idle.clear()
        for worker in idle:
            worker.stop()
        shutil.rmtree(self._temp, ignore_errors=True)

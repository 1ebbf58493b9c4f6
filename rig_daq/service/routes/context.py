"""What the routers share: the run manager, who a token is, and the bounded pools a user's heavy
request runs in (catalog queries in worker processes, exports and the like in a few slots, abort on
threads of its own), so that none of it can take what the running test and its abort need.

No `from __future__ import annotations` here: FastAPI reads these annotations at run time.
"""

import asyncio
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from typing import Any

from fastapi import HTTPException

from rig_daq.store import StoreError
from rig_daq.store.catalog import AnswerTooLarge, QueryError
from rig_daq.store.query_pool import Busy as QueriesBusy
from rig_daq.store.query_pool import PoolLimits, QueryPool, Slots

from ..exports import without_paths
from ..manager import RunManager
from ..users import Directory

MAX_POINTS = 20000
CONTROL_THREADS = 2   # abort's own: never behind a user's request in the shared pool


class Service:
    """The parts of one running service the routers share."""

    def __init__(self, manager: RunManager, directory: Directory, warnings: list[str] | None = None) -> None:
        self.manager, self.directory, self.warnings = manager, directory, list(warnings or [])
        self.limits = limits = PoolLimits.from_store(manager.config.store)
        self.queries = QueryPool(limits)
        self.query_threads = ThreadPoolExecutor(limits.workers, thread_name_prefix="catalog")   # each waits on a worker
        self.control = ThreadPoolExecutor(CONTROL_THREADS, thread_name_prefix="control")
        self.heavy = Slots(limits.workers, limits.per_user, "exports, reports or comparisons")
        self.damaged: list[str] = []   # the catalog's last word on runs it left out (/health)

    @contextmanager
    def bounded(self, user: str) -> Iterator[None]:
        """One of the heavy slots for ``user``'s export, report or comparison, or 429 at once."""
        try:
            self.heavy.take(user)
        except QueriesBusy as exc:
            raise HTTPException(429, str(exc), headers={"Retry-After": str(exc.retry_after_s)}) from None
        try:
            yield
        finally:
            self.heavy.give_back(user)

    async def catalog(self, user: str, sql: str, params: list[Any], max_rows: int) -> dict[str, Any]:
        """One catalog query in a worker process: 429 past the bounds (at once, on the event loop), 422 for
        an answer too large, 400 for a refused query, 503 for a store that cannot be read."""
        loop = asyncio.get_running_loop()
        try:
            place = self.queries.reserve(user)   # on the event loop, before any thread: past the bounds, 429 at once
            result = await loop.run_in_executor(self.query_threads, lambda: self.queries.query(
                user, self.manager.catalog_roots(), sql, params, max_rows=max_rows, reservation=place))
        except QueriesBusy as exc:
            raise HTTPException(429, str(exc), headers={"Retry-After": str(exc.retry_after_s)}) from None
        except AnswerTooLarge as exc:
            raise HTTPException(422, self.no_paths(str(exc))) from None
        except QueryError as exc:
            raise HTTPException(400, self.no_paths(str(exc))) from None
        except StoreError as exc:
            raise HTTPException(503, self.no_paths(str(exc))) from None
        self.damaged = said = [self.no_paths(w) for w in result.warnings]
        return {"columns": result.columns, "rows": result.rows, "truncated": result.truncated, "warnings": said}

    def no_paths(self, text: str) -> str:
        return without_paths(text, self.manager.catalog_roots())

    def close(self) -> None:
        self.queries.close()
        self.query_threads.shutdown(wait=False, cancel_futures=True)
        self.control.shutdown(wait=False, cancel_futures=True)

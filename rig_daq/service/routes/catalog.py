"""Every stored run: /catalog/runs (the Runs page), /catalog/sql and /compare.

No `from __future__ import annotations` here: FastAPI reads these annotations at run time.
"""

from typing import Annotated, Any, Literal

from fastapi import FastAPI, HTTPException, Query, Request
from pydantic import BaseModel, Field

from rig_daq.figures import RUN_SCHEMA
from rig_daq.store import StoreError
from rig_daq.store.catalog import QueryError, RunsQuery
from rig_daq.store.compare import CHANNELS, compare
from rig_daq.store.compare import MAX_RUNS as MAX_COMPARED

from .context import MAX_POINTS, Service

CATALOG_MAX_ROWS = 100_000      # rows a catalog answer holds at most (``truncated`` says when more matched)
CATALOG_MAX_OFFSET = 10_000_000  # the Runs page's paging: beyond any store's count of runs
SORTABLE = tuple(RUN_SCHEMA.names)   # the runs view's columns: what the Runs page sorts on


class SqlRequest(BaseModel):
    sql: str = Field(max_length=20_000, description="one SELECT over runs, plc, thermocouples, loadcell, thermal, "
                                                    "events")


def add_routes(api: FastAPI, service: Service) -> None:
    """This area's routes on the app (on it, not an included router: the sign-in reads each route's path)."""
    manager = service.manager

    @api.get("/catalog/runs", responses={422: {"description": "a bad filter"},
                                         503: {"description": "the store cannot be read"}})
    async def catalog_runs(request: Request, rig: str | None = None, wheel: str | None = None,
                           braking_power_w: float | None = None, outcome: str | None = None,
                           source: str | None = None, since: str | None = None, until: str | None = None,
                           drills: bool | None = None,
                           order_by: Annotated[Literal[SORTABLE], Query(description="the column sorted on")]
                           = "started_utc",
                           desc: bool = True, offset: Annotated[int, Query(ge=0, le=CATALOG_MAX_OFFSET)] = 0,
                           limit: Annotated[int, Query(ge=1, le=CATALOG_MAX_ROWS)] = 1000) -> dict[str, Any]:
        """Every stored run (this rig's data folder and the lab's store), filtered, sorted (newest first
        by default) and paged: ``total`` is how many matched."""
        query = RunsQuery(filters={"rig": rig, "wheel": wheel, "braking_power_w": braking_power_w, "outcome": outcome,
                                   "source": source, "since": since, "until": until, "drills": drills},
                          order_by=order_by, desc=desc, offset=offset, limit=limit, total=True)
        try:
            sql, params = query.sql()
        except QueryError as exc:
            raise HTTPException(422, str(exc)) from None
        user = request.state.user.name
        answer = await service.catalog(user, sql, params, limit)
        at = answer["columns"].index("total")
        answer["total"] = answer["rows"][0][at] if answer["rows"] else \
            (await service.catalog(user, *query.count_sql(), 1))["rows"][0][0]
        answer["columns"].pop(at)
        for row in answer["rows"]:
            row.pop(at)
        answer["offset"] = offset
        filtered = any(v is not None for v in query.filters.values())   # "3 of 8 stored", not "3 stored"
        answer["stored"] = (await service.catalog(user, *RunsQuery().count_sql(), 1))["rows"][0][0] if filtered \
            else answer["total"]
        return answer

    @api.get("/compare", responses={422: {"description": "a bad channel or run id"},
                                    503: {"description": "the store cannot be read"}})
    def compare_runs(request: Request,
                     ids: Annotated[str, Query(description=f"ID1,ID2,… (RIG/ID where two rigs share an id), at "
                                                           f"most {MAX_COMPARED}")],
                     channel: Annotated[Literal[tuple(CHANNELS)], Query()] = "shoe_c",
                     points: Annotated[int, Query(ge=2, le=MAX_POINTS)] = 2000) -> dict[str, Any]:
        """One channel of each stored run on one grid of time since brake-on, with limits, the model's
        curve and the key figures; ``missing`` names the ids the store does not have."""
        try:
            with service.bounded(request.state.user.name):
                return compare(manager.catalog_roots(), ids, channel, points)
        except QueryError as exc:
            raise HTTPException(422, str(exc)) from None
        except StoreError as exc:
            raise HTTPException(503, str(exc)) from None

    @api.post("/catalog/sql", responses={400: {"description": "not one SELECT, or refused"},
                                         503: {"description": "the store cannot be read"}})
    async def catalog_sql(body: SqlRequest, request: Request) -> dict[str, Any]:
        """One read-only SELECT over the views runs, plc, thermocouples, loadcell, thermal and events.
        Only the stores' data files are readable; each query in a worker process bounded by [store]
        (memory, threads, time, the answer's size), a few at once (429 past them)."""
        return await service.catalog(request.state.user.name, body.sql, [], CATALOG_MAX_ROWS)


"""The REST API: start, watch, abort and download tests. OpenAPI at /docs with `serve --api-docs`.

A user's heavy request never takes what the test and its abort need: abort has threads of its own,
catalog queries run in worker processes (rig_daq.store.query_pool) and exports, reports and
comparisons are bounded per user and in all (429 past it); the streams and /rig are async.

No `from __future__ import annotations` here: FastAPI reads these annotations at run time.
"""

import asyncio
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import asynccontextmanager, contextmanager
from pathlib import Path
from typing import Annotated, Any, Literal

from fastapi import Depends, FastAPI, HTTPException, Query, Request, status
from fastapi.responses import FileResponse, JSONResponse, StreamingResponse
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, Field

from rig_daq import __version__, schema
from rig_daq.config import ProtocolConfig
from rig_daq.export import FORMAT_NAMES
from rig_daq.live import clean, sse
from rig_daq.protocol import RequestError, TestRequest
from rig_daq.protocol.request import NOTES_MAX_CHARS, OPERATOR_MAX_CHARS
from rig_daq.runfolder import RunFolderError
from rig_daq.store import StoreError
from rig_daq.store.catalog import AnswerTooLarge, QueryError, catalog_filters
from rig_daq.store.compare import CHANNELS, compare
from rig_daq.store.compare import MAX_RUNS as MAX_COMPARED
from rig_daq.store.query_pool import Busy as QueriesBusy
from rig_daq.store.query_pool import PoolLimits, QueryPool, Slots
from rig_daq.store.twins import RUN_SCHEMA
from rig_daq.thermal import all_wheels

from .access import FAILURES_ALLOWED, OPEN, RULES, AuditLog, SignInGuard, allowed
from .exports import made_for_download, without_paths
from .headers import Audited, SecurityHeaders
from .limits import BodyLimit
from .manager import Busy, RunManager
from .users import ROLES, Directory, User, UsersError

STATIC = Path(__file__).with_name("static")   # the dashboard: our page, and uPlot (MIT, its licence beside it)
MAX_POINTS = 20000
STREAM_CHUNK = 32_768  # bytes a write, about: a late joiner's catch-up shares each turn of the event loop
STREAM_POLL_S = 0.05   # a subscriber reads the log this often: latency bound, no thread per client
BEARER = HTTPBearer(auto_error=False)


CATALOG_MAX_ROWS = 100_000      # rows a catalog answer holds at most (``truncated`` says when more matched)
CATALOG_MAX_OFFSET = 10_000_000  # the Runs page's paging: beyond any store's count of runs
CONTROL_THREADS = 2             # abort's own: never behind a user's request in the shared pool
SORTABLE = tuple(RUN_SCHEMA.names)   # the runs view's columns: what the Runs page sorts on


class SqlRequest(BaseModel):
    sql: str = Field(max_length=20_000, description="one SELECT over runs, plc, thermocouples, loadcell, thermal, "
                                                    "events")


def run_request_model(protocol: ProtocolConfig) -> type[BaseModel]:
    """POST /runs' body, its field descriptions read from the rig's protocol configuration."""
    p = protocol

    class RunRequest(BaseModel):
        wheel: str = Field(description=", ".join(all_wheels()))
        braking_power_w: float = Field(description=f"braking power (W), 0 < P ≤ {p.max_braking_power_w:g} W")
        free_roll_h: float | None = Field(None, description=f"free-roll time (h), default {p.free_roll_h:g}")
        braking_h: float | None = Field(None, description=f"braking time (h), default {p.braking_h:g}")
        operator: str = Field("", description=f"who runs the test (at most {OPERATOR_MAX_CHARS} characters)")
        notes: str = Field("", description=f"free text kept in run.json (at most {NOTES_MAX_CHARS} characters)")
        brake_limit_c: float | None = Field(None, description=f"lowered brake limit (°C; the protocol's is "
                                                              f"{p.brake_limit_c:g})")
        tyre_limit_c: float | None = Field(None, description=f"lowered average tyre limit (°C; the protocol's is "
                                                             f"{p.tyre_limit_c:g})")
        limit_override: str | None = Field(None, description="reason, required to raise a limit")
        faults: list[str] = Field([], description="fault drills KIND@WHEN (e.g. plc-drop@braking+5m); only when "
                                                  "the service runs the simulator (rig-daq serve --sim)")

    return RunRequest


class NewUser(BaseModel):
    name: str = Field(description="1–64 letters, digits, _ . @ -")
    role: Literal[ROLES]


class Created(BaseModel):
    id: str
    url: str
    expected: dict[str, Any] | None = Field(None, description="what the thermal model expects of this test "
                                                              "(a model estimate, not a safety function)")


def create_app(manager: RunManager, users: Directory | str, warnings: list[str] | None = None,
               failed_sign_ins: int = FAILURES_ALLOWED, api_docs: bool = False) -> FastAPI:
    """``users``: who a token is (a bare string: the one service token, an admin); ``warnings``:
    said in /health (plain HTTP beyond loopback); ``failed_sign_ins`` a minute from one address
    before its wrong tokens get 429 (a right one never does); ``api_docs``: /docs, /redoc and
    /openapi.json served (off by default: only /health and the page answer without a token)."""
    directory = Directory(None, users) if isinstance(users, str) else users
    guard, audit = SignInGuard(failed_sign_ins), AuditLog(manager.data_dir / "audit.jsonl")
    limits = PoolLimits.from_store(manager.config.store)
    queries = QueryPool(limits)
    query_threads = ThreadPoolExecutor(limits.workers, thread_name_prefix="catalog")   # each waits on its worker
    control = ThreadPoolExecutor(CONTROL_THREADS, thread_name_prefix="control")
    heavy = Slots(limits.workers, limits.per_user, "exports, reports or comparisons")

    @contextmanager
    def bounded(user: str) -> Iterator[None]:
        """One of the heavy slots for ``user``'s export, report or comparison, or 429 at once."""
        try:
            heavy.take(user)
        except QueriesBusy as exc:
            raise HTTPException(429, str(exc), headers={"Retry-After": str(exc.retry_after_s)}) from None
        try:
            yield
        finally:
            heavy.give_back(user)
    damaged: dict[str, list[str]] = {"runs": []}   # the catalog's last word on runs it left out (/health)

    async def signed_in(request: Request,
                        credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(BEARER)]) -> User | None:
        """The one check, read from access.ACCESS by the route's method and path."""
        route = request.scope.get("route")
        method = "GET" if request.method == "HEAD" else request.method
        role = RULES[(method, route.path)]   # a route missing from the table fails loudly (tests/service/test_access)
        if role == OPEN:
            return None
        address = request.client.host if request.client else "unknown"
        # a right token is always taken: the lockout slows a guesser, never a user (nor their abort)
        user = directory.who(credentials.credentials) if credentials is not None else None
        if user is None:
            wait = guard.blocked_for_s(address)
            if wait > 0:
                raise HTTPException(429, f"too many failed sign-ins from {address}: try again in {wait:.0f} s",
                                    headers={"Retry-After": str(int(wait) + 1)})
            if credentials is not None:   # a token that is no one's: a failed sign-in (none at all is not one)
                guard.failed(address)
            raise HTTPException(status.HTTP_401_UNAUTHORIZED, "missing or wrong bearer token",
                                headers={"WWW-Authenticate": "Bearer"})
        request.state.user, request.state.token = user, credentials.credentials
        if not user.may(role):
            raise HTTPException(403, f"{user.name} is a {user.role}: {method} {route.path} needs {role} or above")
        return user

    @asynccontextmanager
    async def lifespan(app: FastAPI):  # noqa: ANN202
        yield
        # the server is going (SIGTERM, Ctrl-C): a running test stops the rig safely before it does
        stopped = await asyncio.to_thread(manager.shutdown, "the service was stopped (SIGTERM or Ctrl-C)")
        if stopped is not None:
            print(f"rig-daq serve: run {stopped['id']} stopped safely: {stopped.get('outcome')}", flush=True)
        await asyncio.to_thread(manager.close)
        queries.close()
        query_threads.shutdown(wait=False, cancel_futures=True)
        control.shutdown(wait=False, cancel_futures=True)

    docs = {} if api_docs else {"docs_url": None, "redoc_url": None, "openapi_url": None}
    app = FastAPI(title="rig-daq", version=__version__, lifespan=lifespan, dependencies=[Depends(signed_in)], **docs,
                  description="Rolling-road brake test rig: alpine-braking tests over HTTP. Every endpoint but "
                              "/health and the dashboard page (`/`, `/static`) needs `Authorization: Bearer "
                              "<token>`; what each role may call is README's table (rig_daq.service.access).")
    app.state.queries = queries   # the query workers: closed with the app (a test's server without a lifespan too)
    app.add_middleware(BodyLimit)
    app.add_middleware(Audited, audit=audit)
    app.add_middleware(SecurityHeaders)

    @app.exception_handler(RunFolderError)
    async def damaged_run(request: Request, exc: RunFolderError) -> JSONResponse:
        """A run folder's file damaged by hand: named (the run's folder, not the server's path), 422."""
        return JSONResponse({"detail": exc.short}, status_code=422)

    @app.exception_handler(RequestError)
    async def refused(request: Request, exc: RequestError) -> JSONResponse:
        """A request the rig cannot run: the reasons as ever, and each by its field for a form."""
        return JSONResponse({"detail": str(exc), "fields": exc.fields}, status_code=422)
    RunRequest = run_request_model(manager.config.protocol)   # noqa: N806 (a model class, built per config)

    # Cheap reads are async: answered on the event loop, without a hop through the thread pool.
    @app.get("/health")
    async def health() -> dict[str, Any]:
        store = None if manager.store is None else {"not_published": len(manager.sync_problems)}   # no paths: no token
        left_out = [f"{len(damaged['runs'])} stored runs are left out of queries: a file of theirs is damaged (the "
                    "answers' warnings name them)"] if damaged["runs"] else []
        said = list(warnings or []) + left_out
        return {"status": "ok", "version": __version__, "store": store, "warnings": said}

    @app.get("/whoami")
    async def whoami(request: Request) -> dict[str, Any]:
        """The signed-in user, and whether the table lets them start a test (the page's start form)."""
        user = request.state.user
        return {"name": user.name, "role": user.role, "may_start": allowed(user, "POST", "/runs")}

    @app.get("/users")
    def list_users() -> list[dict[str, str]]:
        return _users(lambda f: f.list())

    @app.post("/users", status_code=201)
    def add_user(body: NewUser) -> dict[str, str]:
        """A new user; its token is in this answer and nowhere else."""
        return {"name": body.name, "role": body.role, "token": _users(lambda f: f.add(body.name, body.role))}

    @app.delete("/users/{name}")
    def remove_user(name: str) -> dict[str, str]:
        _users(lambda f: f.remove(name))
        return {"removed": name}

    @app.post("/users/{name}/token")
    def new_token(name: str) -> dict[str, str]:
        return {"name": name, "token": _users(lambda f: f.new_token(name))}

    def _users(change: Any) -> Any:
        if directory.file is None:
            raise HTTPException(409, "this service has no users file: start it with --users FILE")
        try:
            return change(directory.file)
        except UsersError as exc:
            raise HTTPException(422, str(exc)) from None
        finally:
            directory.changed()

    @app.get("/rig")
    async def rig() -> dict[str, Any]:
        return clean(manager.rig_state())

    @app.post("/runs", status_code=201, response_model=Created,
              responses={409: {"description": "a run is active"}, 422: {"description": "invalid request"}})
    def start(body: RunRequest, request: Request) -> Created:
        try:
            fields = body.model_dump()
            test_request = TestRequest(**{k: v for k, v in fields.items() if k != "faults"})
            meta = manager.start(test_request, fields["faults"], by=request.state.user)
        except Busy as exc:
            raise HTTPException(409, str(exc)) from None
        except OSError as exc:
            raise HTTPException(503, f"the rig cannot be reached: {exc}") from None
        return Created(id=meta["id"], url=str(request.url_for("get_run", run_id=meta["id"])),
                       expected=clean(manager.expected(test_request)))

    @app.get("/runs")
    def runs() -> list[dict[str, Any]]:
        return clean(manager.runs())

    @app.get("/runs/{run_id}", responses={404: {"description": "no such run"}})
    def get_run(run_id: str) -> dict[str, Any]:
        meta = manager.run(run_id)
        if meta is None:
            raise HTTPException(404, f"no run {run_id!r}")
        return clean(meta)

    @app.post("/runs/{run_id}/abort", responses={404: {"description": "no such run"}})
    async def abort(run_id: str, request: Request) -> dict[str, Any]:
        """A safe stop, on threads of its own: never behind a query, an export or a report."""
        meta = await asyncio.get_running_loop().run_in_executor(control, lambda: manager.abort(
            run_id, by=request.state.user))
        if meta is None:
            raise HTTPException(404, f"no run {run_id!r}")
        return clean(meta)

    @app.get("/runs/{run_id}/files/{name:path}", responses={404: {"description": "no such file"}})
    def download(run_id: str, name: str) -> FileResponse:
        path = manager.file(run_id, name)
        if path is None:
            raise HTTPException(404, f"no file {name!r} in run {run_id!r}")
        return FileResponse(path, filename=path.name)

    @app.get("/runs/{run_id}/files", responses={404: {"description": "no such run"}})
    def files(run_id: str) -> list[dict[str, Any]]:
        listing = manager.files(run_id)
        if listing is None:
            raise HTTPException(404, f"no run {run_id!r}")
        return listing

    @app.get("/runs/{run_id}/series", responses={404: {"description": "no such run"}})
    def series(run_id: str, points: Annotated[int, Query(ge=2, le=MAX_POINTS)] = 3000) -> dict[str, Any]:
        """The run's plot series from its files, one row a second thinned to at most ``points``."""
        view = manager.series(run_id, points)
        if view is None:
            raise HTTPException(404, f"no run {run_id!r}")
        return clean(view)

    @app.get("/runs/{run_id}/export", responses={404: {"description": "no such run"},
                                                 409: {"description": "the run is still running"},
                                                 422: {"description": "a file of the run folder is missing"}})
    def export_run(run_id: str, request: Request, format: Annotated[Literal[FORMAT_NAMES], Query(description=(  # noqa: A002
            "mdf4 (ASAM MDF 4.10), csv-zip (the folder as one zip) or parquet (a zip of one Parquet file a "
            "stream)"))], images: bool = True) -> FileResponse:
        """A finished run for another tool, as `rig-daq export` makes it."""
        with bounded(request.state.user.name):
            return made_for_download(manager.folder(run_id), run_id, format, images)

    @app.get("/runs/{run_id}/report", responses={404: {"description": "no such run"},
                                                 409: {"description": "the run is still running"},
                                                 422: {"description": "a file of the run folder is missing"}})
    def report(run_id: str, request: Request) -> FileResponse:
        """The test report (PDF) of a finished run, as `rig-daq report` makes it."""
        with bounded(request.state.user.name):
            return made_for_download(manager.folder(run_id), run_id, "report")

    @app.get("/runs/{run_id}/stream", responses={404: {"description": "no such run"}})
    async def stream(run_id: str, request: Request,
                     points: Annotated[int | None, Query(ge=2, le=MAX_POINTS, description=(
                         "first a `history` event: the run so far, one row a second thinned to at most this "
                         "many, then live"))] = None,
                     since: Annotated[Literal["start", "now"], Query(description=(
                         "without `points`: every item from the run's start (the default), or only new ones"))]
                     = "start") -> StreamingResponse:
        """Server-sent events: run, then the test's items (plc, thermocouples, thermal, phase, event,
        prediction) and end. Read it with fetch and the Authorization header (EventSource cannot send one)."""
        meta = manager.run(run_id)
        if meta is None:
            raise HTTPException(404, f"no run {run_id!r}")
        test = manager.test
        live = meta.get("outcome") == "running" and test is not None and test.folder.meta["id"] == run_id
        cursor, history = None, None
        if live and points is not None:
            cursor, history = manager.broadcaster.snapshot(points)
        elif live:
            cursor = manager.broadcaster.subscribe(from_start=since == "start")

        async def events():
            yield sse("run", meta)
            if history is not None:
                yield sse("history", history)
            if cursor is None:
                yield sse("end", meta)
                return
            user, token = request.state.user, request.state.token
            while not await request.is_disconnected():
                if not directory.still(user, token):   # removed, or given a new token: the stream ends
                    return
                chunk = cursor.take(STREAM_CHUNK)
                if chunk:
                    yield chunk   # whole batches of encoded items: no Python per item
                if cursor.done:
                    return
                # a late joiner catching up gives way between writes: the loop keeps answering others
                await asyncio.sleep(STREAM_POLL_S if len(chunk) < STREAM_CHUNK else 0)

        return StreamingResponse(events(), media_type="text/event-stream",
                                 headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})

    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.get("/", include_in_schema=False)
    async def dashboard() -> FileResponse:
        """The lab dashboard: the page needs no token, every data call it makes does."""
        return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-cache"})

    @app.get("/expected", responses={422: {"description": "invalid request"}})
    def expected(wheel: str, braking_power_w: float, braking_h: float | None = None) -> Any:
        """What the thermal model expects of a test before it is started (the start form asks as it is
        filled in). A model estimate, not a safety function."""
        return clean(manager.expected(TestRequest(wheel, braking_power_w, braking_h=braking_h)))

    @app.get("/catalog/runs", responses={422: {"description": "a bad filter"},
                                                           503: {"description": "the store cannot be read"}})
    async def catalog_runs(request: Request, rig: str | None = None, wheel: str | None = None,
                     braking_power_w: float | None = None, outcome: str | None = None, source: str | None = None,
                     since: str | None = None,
                     until: str | None = None, drills: bool | None = None,
                     order_by: Annotated[Literal[SORTABLE], Query(description="the column sorted on")] = "started_utc",
                     desc: bool = True, offset: Annotated[int, Query(ge=0, le=CATALOG_MAX_OFFSET)] = 0,
                     limit: Annotated[int, Query(ge=1, le=CATALOG_MAX_ROWS)] = 1000) -> dict[str, Any]:
        """Every stored run (this rig's data folder and the lab's store), filtered, sorted (newest first
        by default) and paged: ``total`` is how many matched."""
        try:
            where, params = catalog_filters(rig=rig, wheel=wheel, braking_power_w=braking_power_w, outcome=outcome,
                                            source=source, since=since, until=until, drills=drills)
        except QueryError as exc:
            raise HTTPException(422, str(exc)) from None
        sql = (f"SELECT * EXCLUDE (folder), count(*) OVER () AS total FROM runs {where} "
               f"ORDER BY {order_by} {'DESC' if desc else 'ASC'} NULLS LAST, run_id LIMIT {limit} OFFSET {offset}")
        user = request.state.user.name
        answer = await _catalog(user, sql, params, limit)
        at = answer["columns"].index("total")
        answer["total"] = answer["rows"][0][at] if answer["rows"] else await _count(user, where, params)
        answer["columns"].pop(at)
        for row in answer["rows"]:
            row.pop(at)
        answer["offset"] = offset
        return answer

    async def _count(user: str, where: str, params: list[Any]) -> int:
        return (await _catalog(user, f"SELECT count(*) FROM runs {where}", params, 1))["rows"][0][0]

    @app.get("/compare", responses={422: {"description": "a bad channel or run id"},
                                    503: {"description": "the store cannot be read"}})
    def compare_runs(request: Request,
                     ids: Annotated[str, Query(description=f"ID1,ID2,… (RIG/ID where two rigs share an id), at "
                                                           f"most {MAX_COMPARED}")],
                     channel: Annotated[Literal[tuple(CHANNELS)], Query()] = "shoe_c",
                     points: Annotated[int, Query(ge=2, le=MAX_POINTS)] = 2000) -> dict[str, Any]:
        """One channel of each stored run on one grid of time since brake-on, with limits, the model's
        curve and the key figures; ``missing`` names the ids the store does not have."""
        try:
            with bounded(request.state.user.name):
                return clean(compare(manager.catalog_roots(), ids, channel, points))
        except QueryError as exc:
            raise HTTPException(422, str(exc)) from None
        except StoreError as exc:
            raise HTTPException(503, str(exc)) from None

    @app.post("/catalog/sql", responses={400: {"description": "not one SELECT, or refused"},
                                                            503: {"description": "the store cannot be read"}})
    async def catalog_sql(body: SqlRequest, request: Request) -> dict[str, Any]:
        """One read-only SELECT over the views runs, plc, thermocouples, loadcell, thermal and events.
        Only the stores' data files are readable; each query in a worker process bounded by [store]
        (memory, threads, time, the answer's size), a few at once (429 past them)."""
        return await _catalog(request.state.user.name, body.sql, [], CATALOG_MAX_ROWS)

    async def _catalog(user: str, sql: str, params: list[Any], max_rows: int) -> dict[str, Any]:
        loop = asyncio.get_running_loop()
        try:
            place = queries.reserve(user)   # on the event loop, before any thread: past the bounds, 429 at once
            result = await loop.run_in_executor(query_threads, lambda: queries.query(
                user, manager.catalog_roots(), sql, params, max_rows=max_rows, reservation=place))
        except QueriesBusy as exc:
            raise HTTPException(429, str(exc), headers={"Retry-After": str(exc.retry_after_s)}) from None
        except AnswerTooLarge as exc:
            raise HTTPException(422, _no_paths(str(exc))) from None
        except QueryError as exc:
            raise HTTPException(400, _no_paths(str(exc))) from None
        except StoreError as exc:
            raise HTTPException(503, _no_paths(str(exc))) from None
        damaged["runs"] = said = [_no_paths(w) for w in result.warnings]
        return {"columns": result.columns, "rows": result.rows, "truncated": result.truncated, "warnings": said}

    def _no_paths(text: str) -> str:
        return without_paths(text, manager.catalog_roots())

    @app.get("/protocol")
    async def protocol() -> dict[str, Any]:
        """What a start form needs: wheels, bounds and defaults, the limits, the clock, and each column's
        unit (the run folder's schema)."""
        p = manager.config.protocol
        return {"wheels": list(all_wheels()), "max_braking_power_w": p.max_braking_power_w,
                "free_roll_h": p.free_roll_h, "braking_h": p.braking_h, "brake_limit_c": p.brake_limit_c,
                "tyre_limit_c": p.tyre_limit_c, "operator_max_chars": OPERATOR_MAX_CHARS,
                "notes_max_chars": NOTES_MAX_CHARS, "simulated": manager.sim, "speed": manager.speed,
                "units": schema.units()}

    return app

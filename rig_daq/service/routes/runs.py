"""The tests: start one, the runs of this rig, each run's files, series, exports, report and live
stream, and the safe stop (on threads of its own: never behind a query, an export or a report).

No `from __future__ import annotations` here: FastAPI reads these annotations at run time.
"""

import asyncio
from typing import Annotated, Any, Literal

from fastapi import FastAPI, HTTPException, Query, Request
from fastapi.responses import FileResponse, StreamingResponse
from pydantic import BaseModel, Field

from rig_daq.config import ProtocolConfig
from rig_daq.export import FORMAT_NAMES
from rig_daq.live import sse
from rig_daq.plan import NextTest, PlanError, confirm_wheel, load_plan, next_test, runs_of
from rig_daq.protocol import RequestError, TestRequest
from rig_daq.protocol.request import NOTES_MAX_CHARS, OPERATOR_MAX_CHARS
from rig_daq.thermal import all_wheels

from ..exports import made_for_download
from .context import MAX_POINTS, Service

STREAM_CHUNK = 32_768  # bytes a write, about: a late joiner's catch-up shares each turn of the event loop
STREAM_POLL_S = 0.05   # a subscriber reads the log this often: latency bound, no thread per client


def run_request_model(protocol: ProtocolConfig) -> type[BaseModel]:
    """POST /runs' body, its field descriptions read from the rig's protocol configuration."""
    p = protocol

    class RunRequest(BaseModel):
        plan: str | None = Field(None, description="a test plan's name: start its next cell (its wheel, power and "
                                                   "durations); give wheel to confirm the wheel when it changes")
        wheel: str | None = Field(None, description=", ".join(all_wheels()) + "; with plan, the wheel on the rig")
        braking_power_w: float | None = Field(None, description=f"braking power (W), 0 < P ≤ "
                                                                f"{p.max_braking_power_w:g} W (not with plan)")
        free_roll_h: float | None = Field(None, description=f"free-roll time (h), default {p.free_roll_h:g}")
        braking_h: float | None = Field(None, description=f"braking time (h), default {p.braking_h:g}")
        operator: str = Field("", description=f"who runs the test (at most {OPERATOR_MAX_CHARS} characters)")
        notes: str = Field("", description=f"free text kept in run.json (at most {NOTES_MAX_CHARS} characters)")
        specimen: str = Field("", description=f"the wheel's serial or specimen number (at most {OPERATOR_MAX_CHARS} "
                                              "characters; the report's test item)")
        brake_limit_c: float | None = Field(None, description=f"lowered brake limit (°C; the protocol's is "
                                                              f"{p.brake_limit_c:g})")
        tyre_limit_c: float | None = Field(None, description=f"lowered average tyre limit (°C; the protocol's is "
                                                             f"{p.tyre_limit_c:g})")
        limit_override: str | None = Field(None, description="reason, required to raise a limit")
        allow_warm_start: str | None = Field(None, description=f"reason to start though a thermocouple is more than "
                                                               f"{p.start_within_c:g} °C above ambient (logged; the "
                                                               "fit leaves the run out unless asked)")
        faults: list[str] = Field([], description="fault drills KIND@WHEN (e.g. plc-drop@braking+5m); only when "
                                                  "the service runs the simulator (rig-daq serve --sim)")

    return RunRequest


class Created(BaseModel):
    id: str
    url: str
    expected: dict[str, Any] | None = Field(None, description="what the thermal model expects of this test "
                                                              "(a model estimate, not a safety function)")


def planned_cell(service: Service, name: str, fields: dict[str, Any]) -> NextTest:
    """The plan's next cell, its wheel confirmed, written into ``fields`` (RequestError by field otherwise)."""
    data_dir = service.manager.data_dir
    try:
        upcoming = next_test(load_plan(data_dir, name), runs_of(data_dir), power_w=fields["braking_power_w"],
                             free_roll_h=fields["free_roll_h"], braking_h=fields["braking_h"])
        confirm_wheel(upcoming, fields["wheel"])
    except PlanError as exc:
        raise PlanError(service.no_paths(str(exc)), exc.fields) from None
    fields.update(wheel=upcoming.cell.wheel, braking_power_w=upcoming.cell.power_w,
                  free_roll_h=upcoming.plan.free_roll_h, braking_h=upcoming.plan.braking_h)
    return upcoming


def add_routes(api: FastAPI, service: Service) -> None:
    """This area's routes on the app (on it, not an included router: the sign-in reads each route's path)."""
    manager, directory = service.manager, service.directory
    library = manager.library
    RunRequest = run_request_model(manager.config.protocol)   # noqa: N806 (a model class, built per config)

    @api.post("/runs", status_code=201, response_model=Created,
              responses={409: {"description": "a run is active"}, 422: {"description": "invalid request"}})
    def start(body: RunRequest, request: Request) -> Created:
        fields = body.model_dump()
        plan = fields.pop("plan")
        if plan is not None:
            manager.check_idle()   # Busy (409, the app's handler) before the plan is read, as for any second test
        planned = None if plan is None else planned_cell(service, plan, fields)
        if planned is None and (fields["wheel"] is None or fields["braking_power_w"] is None):
            raise RequestError("give wheel and braking_power_w, or plan", {
                k: "required without plan" for k in ("wheel", "braking_power_w") if fields[k] is None})
        test_request = TestRequest(**{k: v for k, v in fields.items() if k != "faults"})
        try:
            meta = manager.start(test_request, fields["faults"], by=request.state.user,
                                 plan=None if planned is None else planned.run_json())
        except OSError as exc:
            raise HTTPException(503, f"the rig cannot be reached: {exc}") from None
        return Created(id=meta["id"], url=str(request.url_for("get_run", run_id=meta["id"])),
                       expected=manager.expected(test_request))

    @api.get("/runs")
    def runs() -> list[dict[str, Any]]:
        return manager.runs()

    @api.get("/runs/{run_id}", responses={404: {"description": "no such run"}})
    def get_run(run_id: str) -> dict[str, Any]:
        meta = manager.run(run_id)
        if meta is None:
            raise HTTPException(404, f"no run {run_id!r}")
        return meta

    @api.post("/runs/{run_id}/abort", responses={404: {"description": "no such run"}})
    async def abort(run_id: str, request: Request) -> dict[str, Any]:
        """A safe stop, on threads of its own: never behind a query, an export or a report."""
        meta = await asyncio.get_running_loop().run_in_executor(service.control, lambda: manager.abort(
            run_id, by=request.state.user))
        if meta is None:
            raise HTTPException(404, f"no run {run_id!r}")
        return meta

    @api.get("/runs/{run_id}/files/{name:path}", responses={404: {"description": "no such file"}})
    def download(run_id: str, name: str) -> FileResponse:
        path = library.file(run_id, name)
        if path is None:
            raise HTTPException(404, f"no file {name!r} in run {run_id!r}")
        return FileResponse(path, filename=path.name)

    @api.get("/runs/{run_id}/files", responses={404: {"description": "no such run"}})
    def files(run_id: str) -> list[dict[str, Any]]:
        listing = library.files(run_id)
        if listing is None:
            raise HTTPException(404, f"no run {run_id!r}")
        return listing

    @api.get("/runs/{run_id}/series", responses={404: {"description": "no such run"}})
    def series(run_id: str, points: Annotated[int, Query(ge=2, le=MAX_POINTS)] = 3000) -> dict[str, Any]:
        """The run's plot series from its files, one row a second thinned to at most ``points``."""
        view = manager.series(run_id, points)
        if view is None:
            raise HTTPException(404, f"no run {run_id!r}")
        return view

    @api.get("/runs/{run_id}/export", responses={404: {"description": "no such run"},
                                                 409: {"description": "the run is still running"},
                                                 422: {"description": "a file of the run folder is missing"}})
    def export_run(run_id: str, request: Request, format: Annotated[Literal[FORMAT_NAMES], Query(description=(  # noqa: A002
            "mdf4 (ASAM MDF 4.10), csv-zip (the folder as one zip) or parquet (a zip of one Parquet file a "
            "stream)"))], images: bool = True) -> FileResponse:
        """A finished run for another tool, as `rig-daq export` makes it."""
        with service.bounded(request.state.user.name):
            return made_for_download(library.folder(run_id), run_id, format, images)

    @api.get("/runs/{run_id}/report", responses={404: {"description": "no such run"},
                                                 409: {"description": "the run is still running"},
                                                 422: {"description": "a file of the run folder is missing"}})
    def report(run_id: str, request: Request) -> FileResponse:
        """The test report (PDF) of a finished run, as `rig-daq report` makes it."""
        with service.bounded(request.state.user.name):
            return made_for_download(library.folder(run_id), run_id, "report")

    @api.get("/runs/{run_id}/stream", responses={404: {"description": "no such run"}})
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


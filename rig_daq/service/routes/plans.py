"""The test plans of this rig's data folder: each plan's matrix of cells, and its report once done
(`POST /runs {"plan": NAME}` starts its next cell: routes.runs).

No `from __future__ import annotations` here: FastAPI reads these annotations at run time.
"""

from typing import Any

from fastapi import FastAPI, HTTPException, Request
from fastapi.responses import FileResponse
from pydantic import BaseModel, Field

from rig_daq.plan import PlanError, list_plans, load_plan, report_folder, runs_of
from rig_daq.plan.cells import accept
from rig_daq.plan.view import plan_view
from rig_daq.protocol.request import OPERATOR_MAX_CHARS

from .context import Service


class Acceptance(BaseModel):
    run_id: str = Field(max_length=300, description="the cell's run that stopped early")
    reason: str = Field(max_length=OPERATOR_MAX_CHARS, description="why the run stands as the cell's result")


REPORT_FILES = {".md": "text/markdown; charset=utf-8", ".json": "application/json", ".png": "image/png"}


def add_routes(api: FastAPI, service: Service) -> None:
    """This area's routes on the app (on it, not an included router: the sign-in reads each route's path)."""
    data_dir = service.manager.data_dir

    def plan_of(name: str) -> Any:
        try:
            return load_plan(data_dir, name)
        except PlanError as exc:
            raise HTTPException(404, service.no_paths(str(exc))) from None

    @api.get("/plans")
    def plans(request: Request) -> list[dict[str, Any]]:
        """Every plan: its counts of cells by state, the next cell, and the fit once done."""
        with service.bounded(request.state.user.name):
            runs = runs_of(data_dir)
            views = [plan_view(data_dir, plan, figures=False, runs=runs) for plan in list_plans(data_dir)]
        return [{k: v[k] for k in ("name", "rig", "counts", "next", "complete", "done")} for v in views]

    @api.get("/plans/{name}", responses={404: {"description": "no such plan"}})
    def plan(name: str, request: Request) -> dict[str, Any]:
        """One plan, cell by cell: state, run, key figures (maximum shoe and tyre, trip), the next cell
        and whether its wheel changes from the last test's (a person confirms it), the fit once done."""
        found = plan_of(name)
        with service.bounded(request.state.user.name):
            return plan_view(data_dir, found)

    @api.post("/plans/{name}/accept", responses={404: {"description": "no such plan"},
                                                 422: {"description": "not an aborted run of the plan"}})
    def accept_run(name: str, body: Acceptance, request: Request) -> dict[str, Any]:
        """Take an aborted cell's run as its result, with the reason and who said so (the plan keeps
        both); the fit follows when that was the last cell."""
        plan_of(name)
        user = request.state.user
        entry = accept(data_dir, name, body.run_id, body.reason, f"{user.name} ({user.role})")
        service.manager.plan_after(name)
        return entry

    @api.get("/plans/{name}/report/{file}", responses={404: {"description": "no such file"}})
    def report(name: str, file: str) -> FileResponse:
        """A file of the plan's report (report.md, summary.json, the plots), never one outside it."""
        plan_of(name)
        folder = report_folder(data_dir, name)
        path = folder / file
        kind = REPORT_FILES.get(path.suffix)
        if kind is None or "/" in file or file.startswith(".") or folder.is_symlink() or path.is_symlink() \
                or not path.is_file():
            raise HTTPException(404, f"no file {file!r} in plan {name}'s report")
        return FileResponse(path, media_type=kind, filename=path.name)

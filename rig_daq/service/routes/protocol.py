"""The rig and the protocol: /health, /rig, /protocol, /expected and the dashboard page.

No `from __future__ import annotations` here: FastAPI reads these annotations at run time.
"""

from pathlib import Path
from typing import Any

from fastapi import FastAPI
from fastapi.responses import FileResponse

from rig_daq import __version__, schema
from rig_daq.protocol import TestRequest
from rig_daq.protocol.request import NOTES_MAX_CHARS, OPERATOR_MAX_CHARS
from rig_daq.thermal import all_wheels
from rig_daq.timeaxis import STEPS_S

from .context import Service

STATIC = Path(__file__).parents[1] / "static"   # the dashboard: our page, and uPlot (MIT, its licence beside it)


def add_routes(api: FastAPI, service: Service) -> None:
    """This area's routes on the app (on it, not an included router: the sign-in reads each route's path)."""
    manager = service.manager

    # Cheap reads are async: answered on the event loop, without a hop through the thread pool.
    @api.get("/health")
    async def health() -> dict[str, Any]:
        store = None if manager.store is None else {"not_published": len(manager.sync_problems)}   # no paths: no token
        left_out = [f"{len(service.damaged)} stored runs are left out of queries: a file of theirs is damaged (the "
                    "answers' warnings name them)"] if service.damaged else []
        return {"status": "ok", "version": __version__, "store": store, "warnings": service.warnings + left_out}

    @api.get("/rig")
    async def rig() -> dict[str, Any]:
        return manager.rig_state()

    @api.get("/", include_in_schema=False)
    async def dashboard() -> FileResponse:
        """The lab dashboard: the page needs no token, every data call it makes does."""
        return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-cache"})

    @api.get("/expected", responses={422: {"description": "invalid request"}})
    def expected(wheel: str, braking_power_w: float, braking_h: float | None = None) -> Any:
        """What the thermal model expects of a test before it is started (the start form asks as it is
        filled in). A model estimate, not a safety function."""
        return manager.expected(TestRequest(wheel, braking_power_w, braking_h=braking_h))

    @api.get("/protocol")
    async def protocol() -> dict[str, Any]:
        """What a start form needs: wheels, bounds and defaults, the limits, the clock, and each column's
        unit and label (the run folder's schema), and the time axis's round steps (rig_daq.timeaxis)."""
        p = manager.config.protocol
        return {"wheels": list(all_wheels()), "max_braking_power_w": p.max_braking_power_w,
                "free_roll_h": p.free_roll_h, "braking_h": p.braking_h, "brake_limit_c": p.brake_limit_c,
                "tyre_limit_c": p.tyre_limit_c, "operator_max_chars": OPERATOR_MAX_CHARS,
                "notes_max_chars": NOTES_MAX_CHARS, "simulated": manager.sim, "speed": manager.speed,
                "units": schema.units(), "labels": schema.labels(), "time_steps_s": list(STEPS_S)}


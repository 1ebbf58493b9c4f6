"""The cold-start check: a test starts from ambient, as the model and the fit assume. Every
thermocouple within `[protocol] start_within_c` of the cold junction, else the start is refused
with the hottest channel and the model's estimate of when the wheel will be cold enough, unless
the request says why it starts warm (`allow_warm_start`), which run.json and events.csv keep."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from drivers.thermocouples import THERMOCOUPLES, TcSample
from rig_daq.thermal import wheel_model

from .safety import Abort

COOLING_STEP_S = 60.0
COOLING_HORIZON_S = 48 * 3600.0
# the thermocouples in the model's bodies: the axle bolt sits in the beam, which has no node of its own
MODEL_BODY = {"beam": "beam", "shoe": "shoe", "bolt": "beam"}


def cooling_time_s(wheel: str, readings_c: Mapping[str, float], camera_c: Mapping[str, float] | None,
                   ambient_c: float, within_c: float) -> float | None:
    """Seconds until every thermocouple's body is within ``within_c`` of ambient by the lumped
    model, the wheel at rest (no friction, no tyre hysteresis); None past 48 h. The rim and tyre
    start at the camera's last reading (ambient without one), the beam at its hotter thermocouple."""
    model = wheel_model(wheel)
    camera = {k: v for k, v in (camera_c or {}).items() if isinstance(v, float) and math.isfinite(v)}
    start = {"beam": max(readings_c[n] for n, body in MODEL_BODY.items() if body == "beam"),
             "shoe": readings_c["shoe"], "rim": camera.get("rim_c", ambient_c),
             "tyre": camera.get("tyre_avg_c", ambient_c)}
    temperatures = np.array([start[s] for s in model.states], dtype=float)
    watched = [model.states.index(body) for body in sorted(set(MODEL_BODY.values()))]
    at_rest = {body: 0.0 for body in ("beam", "tyre")}
    t = 0.0
    while t < COOLING_HORIZON_S:
        if all(temperatures[i] - ambient_c <= within_c for i in watched):
            return t
        temperatures = model.step(temperatures, COOLING_STEP_S, 0.0, ambient_c, heat_w=at_rest)
        t += COOLING_STEP_S
    return None


def hottest_above(temperatures_c: Mapping[str, float], ambient_c: float) -> tuple[str, float]:
    """The channel furthest above ambient, and by how much (°C)."""
    hottest = max(temperatures_c, key=lambda n: temperatures_c[n] - ambient_c)
    return hottest, temperatures_c[hottest] - ambient_c


def cold_start(wheel: str, readings: Mapping[str, TcSample], camera_c: Mapping[str, float] | None,
               ambient_c: float | None, within_c: float, allow_warm_start: str | None) -> dict[str, Any] | None:
    """None when the wheel starts cold; run.json's ``warm_start`` when it is warm and the request
    says why; else Abort naming the hottest channel and the model's time to within the bound."""
    if ambient_c is None or not math.isfinite(ambient_c):
        return None   # no cold junction, nothing to compare with: the thermocouple check has said so
    temps = {n: readings[n].temperature_c for n in THERMOCOUPLES}
    hottest, above = hottest_above(temps, ambient_c)
    if above <= within_c:
        return None
    found = f"the {hottest} is at {temps[hottest]:.1f} °C, {above:.1f} °C above ambient ({ambient_c:.1f} °C)"
    if allow_warm_start:
        return {"reason": allow_warm_start, "channel": hottest, "temperature_c": round(temps[hottest], 2),
                "above_ambient_c": round(above, 2), "start_within_c": within_c}
    wait = cooling_time_s(wheel, temps, camera_c, ambient_c, within_c)
    when = "more than 48 h" if wait is None else f"about {wait / 3600:.1f} h"
    raise Abort(f"check failed: {found}; {when} to within {within_c:g} °C by the model (a wheel at rest, the "
                "model's heat paths of a turning one: it may take longer); wait, or give the reason to start warm "
                "(rig-daq run --allow-warm-start REASON; allow_warm_start over REST)")

"""The thermal model's estimate of when a limit will be reached, from the temperatures measured now.

A model estimate for the technician, not a safety function: the limits are the monitors' (the
safety table), whatever this says. The wheel's lumped model (rig_daq.thermal) starts from the
measured state — beam and shoe from the thermocouples, rim (A2) and tyre (L1) from the camera,
the beam corrected to its body average as in spec §4 — and runs at the current braking power to
the end of braking.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rig_daq.config import PROTOCOL_BRAKE_LIMIT_C, PROTOCOL_TYRE_LIMIT_C
from rig_daq.schema import RunMeta
from rig_daq.thermal import DEFAULT_AMBIENT_C, wheel_model
from rig_daq.thermal.parameters import spec_weights

LIMIT_NAMES = {"shoe": "brake", "tyre": "tyre"}
CURVE_STEP_S = 60.0


class Predictor:
    """Predictions for one test: ``limits_c`` as the test has them ({"shoe": brake, "tyre": tyre})."""

    def __init__(self, wheel: str, limits_c: dict[str, float], ambient_c: float = DEFAULT_AMBIENT_C) -> None:
        self.model = wheel_model(wheel)
        self.limits_c, self.ambient_c = dict(limits_c), ambient_c
        w = spec_weights()
        self._w_b, self._w_r, self._ref = w["W_b"], w["W_r"], w["reference_c"]

    def state(self, beam_c: float, shoe_c: float, rim_c: float, tyre_c: float) -> list[float]:
        """Body averages from the measurements (spec §4: beam and rim weighted against the reference)."""
        return [self._w_b * beam_c + (1 - self._w_b) * self._ref, shoe_c,
                self._w_r * rim_c + (1 - self._w_r) * self._ref, tyre_c]

    def predict(self, state_c: list[float] | None, braking_power_w: float, horizon_s: float) -> dict[str, Any]:
        """The first limit reached within ``horizon_s`` at constant power, and the curve to the horizon.

        ``state_c`` None: from the free-roll steady state (what the model expects before the start).
        """
        times = self.model.time_to_limit(braking_power_w, self.limits_c, initial_c=state_c, ambient_c=self.ambient_c)
        reached = {s: t for s, t in times.items() if t is not None and t <= horizon_s}
        first = min(reached, key=reached.get) if reached else None
        t = np.arange(0.0, max(horizon_s, 0.0) + CURVE_STEP_S, CURVE_STEP_S)
        curve = self.model.simulate(t, braking_power_w, initial_c=state_c, ambient_c=self.ambient_c)
        return {
            "limit": None if first is None else LIMIT_NAMES[first],
            "limit_in_s": None if first is None else round(reached[first], 1),
            "limit_c": None if first is None else self.limits_c[first],
            "braking_power_w": round(float(braking_power_w), 1), "horizon_s": round(horizon_s, 1),
            "curve": {"t_from_now_s": t.tolist(), **{f"{s}_c": np.round(curve[f"{s}_c"].to_numpy(), 2).tolist()
                                                     for s in ("shoe", "tyre")}},
            "note": "model estimate, not a safety function: the limits stop the test whatever this says",
        }


def expected(wheel: str, braking_power_w: float, braking_h: float, limits_c: dict[str, float],
             ambient_c: float = DEFAULT_AMBIENT_C) -> dict[str, Any]:
    """What the model expects of a test before it starts, from the free-roll steady state."""
    out = Predictor(wheel, limits_c, ambient_c).predict(None, braking_power_w, braking_h * 3600)
    out.pop("curve")
    if out["limit"] is None:
        out["words"] = f"the model expects no limit within the {braking_h:g} h of braking"
    else:
        out["words"] = (f"the model expects the {out['limit']} limit ({out['limit_c']:g} °C) about "
                        f"{out['limit_in_s'] / 3600:.1f} h into braking")
    return out


def expected_curve(wheel: str, braking_power_w: float, braking_h: float, limits_c: dict[str, float],
                   ambient_c: float = DEFAULT_AMBIENT_C) -> dict[str, list[float]] | None:
    """The model's shoe and tyre curve from brake-on (``t_s`` since then) for a test of this wheel and
    power, from the free-roll steady state; None for a wheel the model does not know (an old rig's)."""
    from rig_daq.thermal import all_wheels

    if wheel not in all_wheels() or not braking_power_w or braking_power_w <= 0 or not braking_h:
        return None
    curve = Predictor(wheel, limits_c, ambient_c).predict(None, braking_power_w, braking_h * 3600)["curve"]
    return {"t_s": curve["t_from_now_s"], "shoe_c": curve["shoe_c"], "tyre_avg_c": curve["tyre_c"]}


def expected_for(meta: RunMeta) -> dict[str, list[float]] | None:
    """`expected_curve` of the test run.json describes: its wheel, power, braking time, limits, ambient."""
    limits = meta.limits
    return expected_curve(meta.wheel, meta.setpoints.braking_power_w or 0, meta.durations_h.braking or 0,
                          {"shoe": PROTOCOL_BRAKE_LIMIT_C if limits.brake_c is None else limits.brake_c,
                           "tyre": PROTOCOL_TYRE_LIMIT_C if limits.tyre_c is None else limits.tyre_c},
                          DEFAULT_AMBIENT_C if meta.ambient_c is None else meta.ambient_c)

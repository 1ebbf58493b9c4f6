"""The model's estimate of the limits: what it expects before a test, from a measured state, and
that it says it is an estimate. (The full-test checks against the tripped limit are in
tests/test_protocol.py: single-aluminium at 4 kW within 10 %, dual-steel at 2.5 kW none.)"""

import numpy as np
import pytest

from rig_daq.cli.output import estimate_words
from rig_daq.prediction import Predictor, expected
from rig_daq.thermal import wheel_model

LIMITS = {"shoe": 300.0, "tyre": 80.0}


def crossing_s(wheel, power, state, limit_state, limit, hours=4.0):
    """When a fine simulation first reaches the limit: computed apart from time_to_limit."""
    t = np.arange(0.0, hours * 3600 + 1, 1.0)
    path = wheel_model(wheel).simulate(t, power, initial_c=state)[f"{limit_state}_c"].to_numpy()
    above = np.nonzero(path >= limit)[0]
    return None if above.size == 0 else float(t[above[0]])


def test_before_the_start_single_aluminium_at_4kw_meets_the_tyre_limit_about_2_4_h_into_braking():
    e = expected("single-aluminium", 4000.0, 4.0, LIMITS)
    assert e["limit"] == "tyre" and e["limit_c"] == 80.0
    assert e["limit_in_s"] == pytest.approx(crossing_s("single-aluminium", 4000.0, None, "tyre", 80.0), abs=1.0)
    assert e["words"] == "the model expects the tyre limit (80 °C) about 2.4 h into braking"
    assert "not a safety function" in e["note"]
    none = expected("dual-steel", 2500.0, 4.0, LIMITS)
    assert none["limit"] is None and none["words"] == "the model expects no limit within the 4 h of braking"
    brake = expected("dual-cfrp", 4000.0, 4.0, LIMITS)
    assert brake["limit"] == "brake"
    assert brake["limit_in_s"] == pytest.approx(crossing_s("dual-cfrp", 4000.0, None, "shoe", 300.0), abs=1.0)


def test_from_a_measured_state_with_a_lowered_limit_and_a_short_horizon():
    predictor = Predictor("dual-steel", {"shoe": 150.0, "tyre": 80.0}, ambient_c=25.0)
    state = predictor.state(beam_c=60.0, shoe_c=120.0, rim_c=50.0, tyre_c=40.0)
    assert state[0] == pytest.approx(0.2 * 60.0 + 0.8 * 25.0)            # spec §4: the beam's body average
    p = predictor.predict(state, 2500.0, horizon_s=4 * 3600)
    assert p["limit"] == "brake" and p["limit_c"] == 150.0
    assert p["limit_in_s"] == pytest.approx(crossing_s("dual-steel", 2500.0, state, "shoe", 150.0), abs=1.0)
    assert len(p["curve"]["t_from_now_s"]) == len(p["curve"]["shoe_c"]) == 241
    assert p["curve"]["shoe_c"][0] == pytest.approx(120.0, abs=0.01)
    short = predictor.predict(state, 2500.0, horizon_s=p["limit_in_s"] - 60)   # braking ends first
    assert short["limit"] is None and estimate_words(short) == "no limit before the end of braking"
    assert estimate_words(p) == f"brake limit in {p['limit_in_s'] / 3600:.1f} h"

"""The brake limit fired at real-time pace (×1): the release command reaches the PLC on the wire
within the budget, and the rig ends safe with the data on disk (bench/reaction.py measures the
figures; here a generous bound)."""

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from plc_sim import analyser

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))

import reaction  # noqa: E402  (bench/reaction.py: the trip it measures is the one tested here)

BUDGET_S = 0.5   # the goal is p99 ≤ 150 ms; a loaded CI machine gets room, a missed release (≥ 1 s) does not
PACE = 4.0       # up to braking. A thermocouple trips after 3 simulated s without frames (stale, then its
#                  hold): 50 ms at the bench's ×60, too little beside another test on a busy machine; 750 ms at ×4
#                  (at ×8, 1 run in 30 next to a CPU burner tripped on a stale beam before braking)


@pytest.mark.long
@pytest.mark.waits   # real time, little CPU, and timed: after the other long tests, beside short ones
def test_brake_limit_at_real_time_reaches_the_plc_within_budget(tmp_path):
    (trip,) = reaction.trips("brake", 1, pace=PACE, data_dir=tmp_path)
    (run,) = [p for p in tmp_path.iterdir() if (p / "run.json").exists()]
    meta = json.loads((run / "run.json").read_text())
    limit = meta["limits"]["brake_c"]
    assert trip.outcome == "aborted"
    assert trip.reason.startswith("brake temperature ")
    assert f"above the {limit:g} °C limit" in trip.reason
    assert 0.0 < trip.reaction_s <= BUDGET_S, f"release {1e3 * trip.reaction_s:.0f} ms after the crossing frame"
    assert meta["outcome"] == "aborted" and meta["phase"] == "aborted"
    with (run / "plc.csv").open() as handle:
        plc = list(csv.DictReader(handle))
    brake_on = next(float(r["t_s"]) for r in plc if r["phase"] == "braking")
    with (run / "thermocouples.csv").open() as handle:
        shoe = [(float(r["t_s"]), float(r["shoe_c"])) for r in csv.DictReader(handle) if r["shoe_c"]]
    assert max(v for _, v in shoe) > limit      # the crossing sample is on disk
    # the set-up: the free roll left the shoe clear of the limit (by more than its noise), whatever its length
    assert max(v for t, v in shoe if t < brake_on) < limit - reaction.BRAKE_MARGIN_C + 0.5
    last = plc[-1]
    assert last["brake_loop_active"] == "0" and float(last["speed_kmh"]) < 1.0   # the rig ended safe


def test_the_brake_paths_limit_is_above_any_free_roll():
    """The trip's limit sits above the shoe's free-roll steady state for every wheel (the model's, from
    cold), so a free roll of any length never reaches it: the rise is positive and a few °C."""
    from rig_daq.thermal import all_wheels, wheel_model

    for wheel in all_wheels():
        rise = reaction.free_roll_rise_c(wheel)
        t = np.arange(0.0, 8 * 3600.0 + 1, 60.0)
        cold = wheel_model(wheel).simulate(t, np.zeros_like(t), initial_c=np.full(4, 25.0))["shoe_c"]
        assert 0.0 < rise < 10.0, (wheel, rise)
        assert cold.max() <= 25.0 + rise + 1e-6, wheel     # from cold the shoe rises to it, never past it


def test_the_analyser_finds_the_release_on_the_wire():
    """Hand-made DB11 images (drivers.s7.dbmap: brake_loop_on is bit 2 of byte 12): on, on, off."""
    from drivers.s7.dbmap import COMMANDS

    def image(on: bool) -> bytes:
        raw = bytearray(COMMANDS.size)
        raw[12] = 0b100 if on else 0   # DB11.DBX12.2
        return bytes(raw)

    writes = [(1.0, image(True)), (2.0, image(True)), (3.0, image(False)), (4.0, image(False))]
    assert analyser.brake_released(writes, 0.0) == 3.0
    assert analyser.brake_released(writes, 3.5) is None

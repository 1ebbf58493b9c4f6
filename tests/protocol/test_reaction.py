"""The brake limit fired at real-time pace (×1): the release command reaches the PLC on the wire
within the budget, and the rig ends safe with the data on disk (bench/reaction.py measures the
figures; here a generous bound)."""

import csv
import json
import sys
from pathlib import Path

from plc_sim import analyser

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))

import reaction  # noqa: E402  (bench/reaction.py: the trip it measures is the one tested here)

BUDGET_S = 0.5   # the goal is p99 ≤ 150 ms; a loaded CI machine gets room, a missed release (≥ 1 s) does not
PACE = 8.0       # up to braking. A thermocouple trips after 3 simulated s without frames (stale, then its
#                  hold): 50 ms at the bench's ×60, too little beside another test on a busy machine; 375 ms at ×8


def test_brake_limit_at_real_time_reaches_the_plc_within_budget(tmp_path):
    (trip,) = reaction.trips("brake", 1, pace=PACE, data_dir=tmp_path)
    assert trip.outcome == "aborted"
    assert trip.reason.startswith("brake temperature ")
    assert f"above the {reaction.BRAKE_LIMIT_C:g} °C limit" in trip.reason
    assert 0.0 < trip.reaction_s <= BUDGET_S, f"release {1e3 * trip.reaction_s:.0f} ms after the crossing frame"
    (run,) = [p for p in tmp_path.iterdir() if (p / "run.json").exists()]
    meta = json.loads((run / "run.json").read_text())
    assert meta["outcome"] == "aborted" and meta["phase"] == "aborted"
    with (run / "thermocouples.csv").open() as handle:
        shoe = [float(r["shoe_c"]) for r in csv.DictReader(handle) if r["shoe_c"]]
    assert max(shoe) > reaction.BRAKE_LIMIT_C      # the crossing sample is on disk
    with (run / "plc.csv").open() as handle:
        last = list(csv.DictReader(handle))[-1]
    assert last["brake_loop_active"] == "0" and float(last["speed_kmh"]) < 1.0   # the rig ended safe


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

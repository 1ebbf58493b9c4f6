"""Each instrument's calibration ([calibration] in rig.toml): kept in run.json at the start, a warning
in events.csv and from `rig-daq check` when one is due or past due (a test is not refused for it),
and listed in the test report with the certificate, its due date and whether it was past due."""

import json
import tomllib
from datetime import UTC, date, datetime, timedelta

import pandas as pd
from pypdf import PdfReader

from rig_daq.commissioning import check_calibration
from rig_daq.config import RigConfig, parse_config
from rig_daq.protocol import AlpineTest, TestRequest
from rig_daq.rig.simulated import simulated_rig

TODAY = datetime.now(UTC).date()
PAST, SOON, LATER = (TODAY + timedelta(days=d) for d in (-21, 10, 200))


def calibrated(**due: date) -> RigConfig:
    lab = '[rig]\nlab = "Vehicle Dynamics Lab, Building 4"\n'
    tables = "".join(f'[calibration.{name}]\nreference = "CAL-{name}"\ndue = "{day.isoformat()}"\n'
                     for name, day in due.items())
    return parse_config(tomllib.loads(lab + tables))


def test_the_check_warns_of_a_calibration_due_and_passes_one_in_date():
    assert check_calibration(RigConfig(), TODAY) is None                      # none recorded: no line
    fine = check_calibration(calibrated(shoe=LATER, camera=LATER), TODAY)
    assert fine.ok and not fine.warning and "in date: shoe CAL-shoe" in fine.detail
    due = check_calibration(calibrated(shoe=PAST, camera=SOON, loadcell=LATER), TODAY)
    assert due.ok and due.warning                                              # a warning, not a failure
    assert f"the shoe thermocouple's calibration CAL-shoe was due {PAST}, 21 days ago: recalibrate it" in due.detail
    assert f"the camera's calibration CAL-camera is due {SOON}, in 10 days" in due.detail
    assert "loadcell" not in due.detail


def test_a_run_keeps_its_calibrations_and_its_report_lists_them(tmp_path, cli):
    config = calibrated(shoe=PAST, beam=LATER)
    with simulated_rig(config) as io:
        meta = AlpineTest(io, TestRequest("dual-steel", 2500, 0.01, 0.05, operator="T. Ndlovu", specimen="W-0042"),
                          tmp_path).run()
    assert meta["outcome"] == "completed"                  # a past-due calibration: said, not refused
    folder = tmp_path / meta["id"]
    assert json.loads((folder / "run.json").read_text())["calibration"] == {
        "shoe": {"reference": "CAL-shoe", "due": PAST.isoformat()}, "beam": {"reference": "CAL-beam",
                                                                           "due": LATER.isoformat()}}
    events = pd.read_csv(folder / "events.csv")
    warned = events[events["kind"] == "warning"]["message"].tolist()
    assert any(m.startswith("the shoe thermocouple's calibration CAL-shoe was due") for m in warned), warned
    code, _, err = cli("report", folder, "--out", tmp_path / "r.pdf")
    assert code == 0, err
    text = "\n".join(page.extract_text() for page in PdfReader(tmp_path / "r.pdf").pages)
    assert f"shoe      certificate CAL-shoe, next due {PAST}  — PAST DUE at the test's start" in text
    assert f"beam      certificate CAL-beam, next due {LATER}" in text and "W-0042" in text
    assert "Laboratory       Vehicle Dynamics Lab, Building 4" in text                  # the title block's lab

"""The alpine-braking test end to end on the simulator: outcomes, limits, faults, run folder."""

import json
import subprocess
import sys

import pandas as pd
import pytest

from rig_daq.config import ProtocolConfig
from rig_daq.protocol import AlpineTest, RequestError, TestRequest, validate
from rig_daq.rig.simulated import simulated_rig
from rig_daq.runfolder import active_run, recover_interrupted


def run_test(tmp_path, wheel, power, free_roll_h, braking_h, **request):
    """Run a test on the lockstep simulator in this process."""
    with simulated_rig(wheel=wheel) as io:
        meta = AlpineTest(io, TestRequest(wheel, power, free_roll_h, braking_h, **request), tmp_path).run()
        return meta, tmp_path / meta["id"]


WARM_FREE_ROLL_H = 0.25   # the free-roll power's 10 min mean after the loss fit's first 5 min
WARM = "the simulator starts at the plant's free-roll steady state"   # single-aluminium's shoe: ~9 °C above ambient


def run_to_the_limit(tmp_path, wheel, power, seen=None):
    """A 4 h braking as `rig-daq run --sim --plant physical` runs it (simulator in its own processes;
    a plant that is not the model, so the prediction is checked on data the model did not make), the
    wheel starting at the plant's free-roll steady state (`warm`), so a short free roll stands for
    the protocol's 4 h; returns the plant's and PLC's state at the end with it. ``seen``: a list that
    gets the test's status 30 min into braking."""
    def progress(status):
        if seen is not None and not seen and status["phase"] == "braking" and status["phase_t_s"] >= 1800:
            seen.append(status)
    with simulated_rig(wheel=wheel, process=True, warm=True, plant="physical") as io:
        request = TestRequest(wheel, power, WARM_FREE_ROLL_H, 4.0, allow_warm_start=WARM)
        meta = AlpineTest(io, request, tmp_path, progress=progress).run()
        return meta, tmp_path / meta["id"], io.simulator.snapshot()


def braking_started_s(folder):
    plc = read(folder, "plc.csv")
    return float(plc.loc[plc["phase"] == "braking", "t_s"].iloc[0])


def read(folder, name):
    return pd.read_csv(folder / name)


@pytest.mark.long(cores=1.6)   # CPU-s / wall s, serially (bench/suite_cpu.py)
def test_dual_steel_full_protocol_completes_with_complete_files_and_drift(tmp_path):
    out = subprocess.run([sys.executable, "-m", "rig_daq", "run", "--sim", "--wheel", "dual-steel", "--power", "2500",
                          "--out", str(tmp_path), "--json", "--operator", "ci"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    meta = json.loads(out.stdout)
    assert meta["outcome"] == "completed" and meta["abort_reason"] is None
    folder = tmp_path / meta["id"]
    assert json.loads((folder / "run.json").read_text()) == meta
    plc, tcs = read(folder, "plc.csv"), read(folder, "thermocouples.csv")
    thermal, load, events = read(folder, "thermal.csv"), read(folder, "loadcell.csv"), read(folder, "events.csv")
    for frame in (plc, tcs, thermal, load, events):
        assert frame.columns[0] == "t_s" and frame["t_s"].is_monotonic_increasing
    duration = tcs["t_s"].iloc[-1]
    assert duration > 8 * 3600
    assert len(tcs) == pytest.approx(duration * 10, abs=5)          # 10 Hz, no gap
    assert len(plc) == pytest.approx(duration, abs=2) and len(load) == len(plc)
    assert tcs["t_s"].diff().max() < 0.11 and plc["t_s"].diff().max() < 1.01
    assert (tcs[["beam_status", "shoe_status", "bolt_status"]] == "ok").all().all()
    assert len(thermal) == pytest.approx(duration / 30, abs=3)
    assert len(list((folder / "camera").glob("IR_*.jpg"))) == len(thermal)
    braking = plc[plc["phase"] == "braking"].set_index("t_s")["braking_power_w"]
    assert braking.index[-1] - braking.index[0] == pytest.approx(4 * 3600, abs=2)
    start = braking.iloc[60:360].mean()
    end = braking.iloc[-300:].mean()
    assert start == pytest.approx(2500.0, abs=50)
    assert end - start == pytest.approx(2703 - 2506, rel=0.3)       # spec §2: dual steel drifts up ~200 W
    assert tcs["shoe_c"].max() < 300 and thermal["tyre_avg_c"].max() < 80
    phases = events.loc[events["kind"] == "phase", "message"].tolist()
    assert phases == ["checks", "loading", "spin-up", "free-roll", "braking", "stopping", "done"]
    assert meta["prediction_at_brake_on"]["limit"] is None                  # the model expects no limit
    assert meta["setpoints"]["free_roll_power_w"] > 0 and meta["operator"] == "ci"
    last = plc.iloc[-1]
    assert last["speed_kmh"] < 0.5 and last["axle_force_n"] < 500 and last["braking_pressure_bar"] < 0.1


def test_dual_steel_at_4kw_stays_under_both_limits_by_the_model():
    """The lumped model (which is the lumped plant) from the free-roll steady state: 4 h of 4 kW on
    the dual-steel wheel take the shoe past 200 °C and under 300 °C, the tyre under 80 °C. Before,
    this was an 8 h simulated run asserting the same range on its CSV."""
    from rig_daq.prediction import expected_curve

    curve = expected_curve("dual-steel", 4000.0, 4.0, {"shoe": 300.0, "tyre": 80.0})
    assert 200 < max(curve["shoe_c"]) < 300 and max(curve["tyre_avg_c"]) < 80
    assert curve["t_s"][-1] == pytest.approx(4 * 3600, abs=60)


@pytest.mark.long(cores=1.7)   # CPU-s / wall s, serially (bench/suite_cpu.py)
def test_single_aluminium_at_4kw_is_stopped_by_the_tyre_limit(tmp_path):
    seen = []
    meta, folder, end = run_to_the_limit(tmp_path, "single-aluminium", 4000, seen)
    brake_on = braking_started_s(folder)
    # the model's estimate 30 min into braking, against when the physical plant's tyre tripped: late,
    # as bench/fidelity.py finds (a hot tyre's film carries less per °C than the model's linear path),
    # by +9.8 % of the time from brake-on on the nominal plant and +9.8 to +19.4 % over eight of the lab's days
    prediction = seen[0]["prediction"]
    assert prediction["limit"] == "tyre" and prediction["t_s"] >= brake_on + 1740
    actual_in_s = meta["abort_t_s"] - prediction["t_s"]
    predicted_at_s, crossed_s = prediction["t_s"] - brake_on + prediction["limit_in_s"], meta["abort_t_s"] - brake_on
    error_pct = 100 * (predicted_at_s - crossed_s) / crossed_s
    print(f"tyre limit predicted 30 min into braking: in {prediction['limit_in_s']:.0f} s; "
          f"tripped {actual_in_s:.0f} s later ({error_pct:+.1f} % of the time from brake-on)")
    assert 0 < error_pct < 25, error_pct
    assert meta["prediction_at_brake_on"]["limit"] == "tyre" and "curve" not in meta["prediction_at_brake_on"]
    assert meta["outcome"] == "aborted" and "average tyre temperature" in meta["abort_reason"]
    thermal = read(folder, "thermal.csv")
    assert thermal["tyre_avg_c"].iloc[-1] > 80 or thermal["tyre_avg_c"].max() > 80
    assert brake_on < meta["abort_t_s"] < brake_on + 4 * 3600          # during braking
    assert not end["safe_state"] and end["braking_power_w"] == 0
    assert end["speed_kmh"] < 0.5 and end["axle_force_n"] < 500


@pytest.mark.long(cores=1.7)   # CPU-s / wall s, serially (bench/suite_cpu.py)
def test_dual_cfrp_at_4kw_is_stopped_by_the_brake_limit(tmp_path):
    meta, folder, end = run_to_the_limit(tmp_path, "dual-cfrp", 4000)
    assert meta["outcome"] == "aborted" and meta["abort_reason"].startswith("brake temperature")
    tcs = read(folder, "thermocouples.csv")
    at = tcs[tcs["t_s"] <= meta["abort_t_s"] + 1e-6]
    assert at["shoe_c"].iloc[-1] > 300 and at["shoe_c"].iloc[:-1].max() <= 300
    events = read(folder, "events.csv")
    assert events["kind"].eq("limit").any()
    assert end["braking_power_w"] == 0 and end["pressure_bar"] < 0.1


def test_request_checks_and_limits():
    config = ProtocolConfig()
    with pytest.raises(RequestError, match="braking power must be > 0 and <= 4000 W"):
        validate(TestRequest("dual-steel", 4500), config)
    with pytest.raises(RequestError, match="unknown wheel"):
        validate(TestRequest("dual-wood", 1000), config)
    with pytest.raises(RequestError, match="free-roll time must be at least 10 s"):
        validate(TestRequest("dual-steel", 1000, free_roll_h=0), config)
    with pytest.raises(RequestError, match="needs an explicit override"):
        validate(TestRequest("dual-steel", 1000, brake_limit_c=350), config)
    request, limits = validate(TestRequest("dual-steel", 1000, brake_limit_c=250, tyre_limit_c=70), config)
    assert (limits.brake_c, limits.tyre_c, limits.raised) == (250, 70, False) and request.free_roll_h == 4.0
    with pytest.raises(RequestError, match="operator must be text of at most 200 characters, got 2000000"):
        validate(TestRequest("dual-steel", 1000, operator="x" * 2_000_000), config)
    with pytest.raises(RequestError, match="free-roll time must be at least 10 s"):
        validate(TestRequest("dual-steel", 1000, free_roll_h=0.002), config)
    lab = ProtocolConfig(brake_limit_c=250.0, tyre_limit_c=70.0)        # the limits are the protocol's
    _, site = validate(TestRequest("dual-steel", 1000), lab)
    assert (site.brake_c, site.tyre_c) == (250.0, 70.0)
    with pytest.raises(RequestError, match="brake limit 260 °C is above the 250 °C of the protocol"):
        validate(TestRequest("dual-steel", 1000, brake_limit_c=260), lab)
    _, raised = validate(TestRequest("dual-steel", 1000, brake_limit_c=320, limit_override="drum replaced"), config)
    assert raised.raised and raised.override == "drum replaced"


def test_lowered_limit_stops_earlier_and_is_recorded(tmp_path):
    meta, folder = run_test(tmp_path, "dual-steel", 4000, 0.01, 1.0, brake_limit_c=100.0)
    assert meta["outcome"] == "aborted" and "above the 100 °C limit" in meta["abort_reason"]
    assert meta["limits"] == {"brake_c": 100.0, "tyre_c": 80.0, "raised": False, "override": None}
    assert braking_started_s(folder) < meta["abort_t_s"] < braking_started_s(folder) + 3600   # earlier: in braking


def test_bad_request_creates_nothing(tmp_path):
    out = subprocess.run([sys.executable, "-m", "rig_daq", "run", "--sim", "--wheel", "dual-steel", "--power", "5000",
                          "--out", str(tmp_path / "data")], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "<= 4000 W" in out.stderr
    assert not (tmp_path / "data").exists()


def test_interrupted_run_is_recognised(tmp_path):
    folder = tmp_path / "20260101T000000Z-dual-steel-2500W"
    folder.mkdir()
    (folder / "run.json").write_text(json.dumps({"id": folder.name, "outcome": "running"}))
    (folder / "run.lock").write_text("999999999")
    (folder / "plc.csv").write_text("t_s,utc\n0.0,x\n1.0,y\n17.0,z\n18.")
    assert active_run(tmp_path) is None
    [run] = recover_interrupted(tmp_path)
    assert run.outcome == "interrupted" and run.abort_t_s == 17.0
    assert json.loads((folder / "run.json").read_text())["outcome"] == "interrupted"
    assert not (folder / "run.lock").exists()


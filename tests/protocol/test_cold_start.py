"""The cold-start check: a warm wheel is refused before anything moves, naming its hottest
thermocouple and the model's time to within `[protocol] start_within_c`; a reason starts it anyway,
kept in run.json and events.csv, and the fit leaves such a run out unless asked. On the lockstep
simulator started warm, and against the standalone simulator, which keeps its wheel's heat."""

import json
import re
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from rig_daq.analysis.runs import AnalysisError, load_run, load_runs
from rig_daq.config import ProtocolConfig
from rig_daq.protocol import AlpineTest, RequestError, TestRequest, validate
from rig_daq.rig.simulated import simulated_rig
from rig_daq.thermal import wheel_model
from tests.conftest import free_port, rig_daq

WHEEL = "single-aluminium"   # at its free-roll steady state the beam's hot end is ~12 °C above ambient
WITHIN_C = ProtocolConfig().start_within_c
REFUSED = re.compile(r"check failed: the (\w+) is at ([\d.]+) °C, ([\d.]+) °C above ambient \(([\d.]+) °C\); "
                     rf"about ([\d.]+) h to within {WITHIN_C:g} °C by the model")


@pytest.fixture(scope="module")
def warm_rig():
    """The lockstep simulator in this process, its wheel at the model's free-roll steady state."""
    with simulated_rig(wheel=WHEEL, warm=True) as io:
        yield io


def hours_to_cold(wheel, start_c, ambient_c, within_c):
    """When the wheel at rest (no friction, no hysteresis) is within ``within_c`` of ambient at the
    beam and shoe, by the model's closed-form path on a 1 min grid (not the check's stepping)."""
    at_rest = wheel_model(wheel, Q_friction=0.0, Q_hysteresis=0.0)
    t = np.arange(0.0, 48 * 3600.0, 60.0)
    path = at_rest.simulate_array(t, 0.0, [start_c[s] for s in at_rest.states], ambient_c)
    cold = (path[:, [at_rest.states.index("beam"), at_rest.states.index("shoe")]] - ambient_c <= within_c).all(axis=1)
    return t[np.argmax(cold)] / 3600


def test_a_warm_wheel_is_refused_before_anything_moves(warm_rig, tmp_path):
    warm_rig.simulator.rest()
    meta = AlpineTest(warm_rig, TestRequest(WHEEL, 2500, 0.01, 0.01), tmp_path).run()
    assert meta["outcome"] == "aborted" and "warm_start" not in meta
    found = REFUSED.search(meta["abort_reason"])
    assert found, meta["abort_reason"]
    channel, temperature, above, ambient, hours = found.group(1), *map(float, found.groups()[1:])
    folder = tmp_path / meta["id"]
    tcs, thermal = pd.read_csv(folder / "thermocouples.csv"), pd.read_csv(folder / "thermal.csv")
    last = tcs.iloc[-1]
    excess = {name: last[f"{name}_c"] - last["cold_junction_c"] for name in ("beam", "shoe", "bolt")}
    assert channel == max(excess, key=excess.get) and above == pytest.approx(excess[channel], abs=0.3)
    assert above > WITHIN_C and ambient == pytest.approx(meta["ambient_c"], abs=0.05)
    assert temperature == pytest.approx(ambient + above, abs=0.11)
    start = {"beam": max(last["beam_c"], last["bolt_c"]), "shoe": last["shoe_c"],
             "rim": thermal["rim_c"].iloc[-1], "tyre": thermal["tyre_avg_c"].iloc[-1]}
    assert hours == pytest.approx(hours_to_cold(WHEEL, start, ambient, WITHIN_C), abs=0.1)
    events = pd.read_csv(folder / "events.csv")
    assert events.loc[events["kind"] == "phase", "message"].tolist() == ["checks", "stopping", "aborted"]
    plc = pd.read_csv(folder / "plc.csv")
    assert not plc["load_active"].any() and not plc["drive_running"].any() and plc["speed_kmh"].max() < 0.5


def test_a_reason_starts_it_logged_and_the_fit_leaves_it_out(warm_rig, tmp_path):
    warm_rig.simulator.rest()
    reason = "repeat of run 12 on the same shift"
    request = TestRequest(WHEEL, 2500, 0.01, 0.09, allow_warm_start=reason)   # 0.09 h: a braking the fit takes
    meta = AlpineTest(warm_rig, request, tmp_path).run()
    assert meta["outcome"] == "completed"
    warm = meta["warm_start"]
    assert warm["reason"] == reason and warm["above_ambient_c"] > WITHIN_C and warm["start_within_c"] == WITHIN_C
    folder = tmp_path / meta["id"]
    assert json.loads((folder / "run.json").read_text())["warm_start"] == warm
    events = pd.read_csv(folder / "events.csv")["message"].tolist()
    allowed = next(m for m in events if m.startswith("warm start allowed"))
    assert f"the {warm['channel']} is {warm['above_ambient_c']:.1f} °C above ambient" in allowed and reason in allowed
    assert events.index(allowed) < events.index("loading")
    with pytest.raises(AnalysisError, match="started warm.*--include-warm-starts"):
        load_runs([folder])
    assert load_run(folder, warm_starts=True).run_id == meta["id"]


@pytest.mark.parametrize("reason", ["", "   ", "x" * 201, 12])
def test_a_warm_start_needs_a_reason_in_words(reason):
    with pytest.raises(RequestError) as info:
        validate(TestRequest(WHEEL, 2500, allow_warm_start=reason), ProtocolConfig())
    assert set(info.value.fields) == {"allow_warm_start"}


@pytest.mark.waits   # about 45 s of the service's real time, little CPU: started beside a long test
def test_the_standalone_simulator_keeps_its_heat_and_the_next_test_is_refused(tmp_path):
    """Two `rig-daq run --config rig.toml` in a row against `python -m plc_sim` (×60): the second finds
    the brake still hot from the first and starts nothing."""
    can = free_port()
    sim = subprocess.Popen([sys.executable, "-m", "plc_sim", "--speed", "60", "--camera-size", "160x120",
                            "--export-dir", str(tmp_path / "camera"), "--can-interface", "socketcand",
                            "--can-channel", str(can), "--s7-port", str(free_port()), "--modbus-port",
                            str(free_port()), "--rig-toml", str(tmp_path / "rig.toml"), "--status-every", "100"],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 30
        for line in sim.stdout:   # the simulator says when its rig.toml is written
            if "wrote" in line:
                break
            assert time.monotonic() < deadline, "the simulator wrote no rig.toml"
        else:
            pytest.fail("the simulator ended before it wrote its rig.toml")
        with (tmp_path / "rig.toml").open("a") as toml:   # targets held 1 s, not 5: 8 s less of real time
            toml.write("\n[protocol]\nsettle_s = 1.0\n")
        args = ["run", "--config", tmp_path / "rig.toml", "--wheel", "dual-steel", "--power", "4000",
                "--free-roll-h", "0.003", "--braking-h", "0.003", "--json", "--quiet"]
        first = rig_daq(*args, "--out", tmp_path / "first")
        assert first.returncode == 0, first.stderr[-2000:]
        second = rig_daq(*args, "--out", tmp_path / "second")
        assert second.returncode == 3, second.stderr[-2000:]
        meta = json.loads(second.stdout)
        found = REFUSED.search(meta["abort_reason"])
        assert found and found.group(1) == "shoe" and float(found.group(3)) > WITHIN_C, meta["abort_reason"]
        plc = pd.read_csv(tmp_path / "second" / meta["id"] / "plc.csv")
        assert not plc["drive_running"].any() and not plc["load_active"].any()
        checked = rig_daq("check", "--config", tmp_path / "rig.toml", "--json", "--seconds", "1",
                          "--data-dir", tmp_path / "first")   # what a technician runs before leaving: the same word
        assert checked.returncode == 1, checked.stdout + checked.stderr
        wheel = {d["name"]: d for d in json.loads(checked.stdout)["devices"]}["wheel temperature"]
        assert not wheel["ok"] and wheel["values"]["hottest"] == "shoe" and "--allow-warm-start" in wheel["next_step"]
    finally:
        sim.terminate()
        sim.communicate(timeout=20)

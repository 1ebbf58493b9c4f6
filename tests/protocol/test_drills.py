"""Every fault drill through `rig-daq run --sim --fault KIND@WHEN`, as a lab would rehearse it: the
simulator in its own processes, every value over the wires. Each ends with exit 3, run.json's
reason naming the fault, the safe stop (or the PLC's own watchdog) in events.csv, and every
sample up to the fault on disk."""

import json
import subprocess
import sys

import pandas as pd
import pytest

from plc_sim.drills import DRILLS, DrillError, parse_drill, parse_drills

SHORT = ["--free-roll-h", "0.1", "--braking-h", "0.3"]
REASONS = {
    "plc-drop": "PLC unreachable for", "plc-freeze": "PLC unreachable for",
    "plc-stop": "PLC scan counter unchanged", "e-stop": "PLC safe state",
    "heartbeat-stop": "PLC heartbeat watchdog", "shoe-open": "thermocouple shoe: open circuit",
    "beam-freeze": "thermocouple beam: frozen", "thermocouple-jump": "thermocouple shoe: implausible",
    "load-leak": "below the 20000 N setpoint", "load-spike": "axle overload",
    "loadcell-offline": "load cell silent for",
    "ppr-saturate": "braking pressure: the pressure regulator is at its limit", "drive-fault": "drive fault",
    "camera-stop": "camera silent for", "camera-corrupt": "camera silent for",
}
SAFE_STOP = ["safe stop: brake released", "safe stop: wheel stopped", "safe stop: axle unloaded"]


def rig_daq(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "rig_daq", *args], capture_output=True, text=True, timeout=timeout)


def test_every_drill_kind_has_an_expected_reason():
    assert set(REASONS) == set(DRILLS)


@pytest.mark.parametrize("kind", sorted(DRILLS))
def test_drill_ends_in_the_safe_state_with_its_reason_and_data_on_disk(tmp_path, kind):
    out = rig_daq("run", "--sim", "--wheel", "dual-steel", "--power", "2500", "--out", str(tmp_path), *SHORT,
                  "--fault", f"{kind}@braking+1m", "--json", "--quiet")
    assert out.returncode == 3, out.stderr[-2000:]
    assert "Traceback" not in out.stderr
    meta = json.loads(out.stdout)
    assert REASONS[kind] in meta["abort_reason"], meta["abort_reason"]
    folder = tmp_path / meta["id"]
    assert json.loads((folder / "run.json").read_text()) == meta
    [fired] = meta["drills_fired"]
    events = pd.read_csv(folder / "events.csv")
    braking_at = events.loc[events["message"] == "braking", "t_s"].iloc[0]
    assert fired["fault"] == f"{kind}@braking+1m" and fired["t_s"] == pytest.approx(braking_at + 60, abs=1.5)
    assert fired["t_s"] < meta["abort_t_s"] < fired["t_s"] + 75
    messages = events["message"].tolist()
    assert any(m.startswith(f"fault drill {kind}@braking+1m") for m in messages)
    assert f"abort: {meta['abort_reason']}" in messages
    after = messages[messages.index("stopping"):]
    watchdog = [m for m in after if "heartbeat watchdog releases the brake" in m or "the PLC is not scanning" in m]
    assert [m for m in after if m in SAFE_STOP] == SAFE_STOP or watchdog, after
    assert after[-1] == "aborted"
    tcs, plc = pd.read_csv(folder / "thermocouples.csv"), pd.read_csv(folder / "plc.csv")
    assert tcs["t_s"].iloc[-1] >= meta["abort_t_s"] and tcs["t_s"].diff().max() < 0.11   # no sample lost
    assert plc.loc[plc["t_s"] <= fired["t_s"], "t_s"].diff().max() <= 1.01                # 1 Hz up to the fault
    if kind == "camera-corrupt":
        assert any(m.startswith("camera export skipped") for m in messages)
    if not watchdog:
        last = plc.iloc[-1]
        assert last["braking_pressure_bar"] < 0.1 and last["speed_kmh"] < 0.5 and last["axle_force_n"] < 500


@pytest.mark.parametrize("spec, words", [
    ("melt-down@5h", "unknown fault 'melt-down'"),
    ("plc-drop", "bad time"),
    ("plc-drop@soon", "bad time"),
    ("plc-drop@braking+5", "bad time"),
    ("plc-drop@braking+1h", "after the end of braking"),
])
def test_a_bad_drill_is_refused_with_the_list_and_nothing_is_written(tmp_path, spec, words):
    out = rig_daq("run", "--sim", "--wheel", "dual-steel", "--power", "2500", "--out", str(tmp_path / "data"),
                  *SHORT, "--fault", spec, timeout=60)
    assert out.returncode == 2 and words in out.stderr, out.stderr
    if "unknown" in words:
        assert all(kind in out.stderr for kind in DRILLS)
    assert not (tmp_path / "data").exists()


def test_drill_times_parse():
    assert parse_drill("shoe-open@5h").offset_s == 18000 and parse_drill("shoe-open@5h").phase is None
    assert parse_drill("shoe-open@90m").offset_s == 5400
    d = parse_drill("load-leak@braking+5m")
    assert (d.phase, d.offset_s) == ("braking", 300) and d.due("braking", 100.0, 400.0)
    assert not d.due("braking", 100.0, 399.0) and not d.due("free-roll", 0.0, 1e6)
    assert parse_drill("camera-stop@free-roll").offset_s == 0
    with pytest.raises(DrillError):
        parse_drills(["camera-stop@free-roll+30m"], free_roll_h=0.1, braking_h=0.3)


def test_help_lists_every_drill_and_the_limits_from_the_protocol():
    out = rig_daq("run", "--help", timeout=60)
    assert out.returncode == 0
    for kind, (what, _) in DRILLS.items():
        assert kind in out.stdout and what.split()[0] in out.stdout
    assert "the protocol's 300 °C" in out.stdout and "the protocol's 80 °C" in out.stdout


def test_drills_need_the_simulator(tmp_path):
    config = tmp_path / "rig.toml"
    config.write_text("[plc]\nport = 1\n")
    out = rig_daq("run", "--config", str(config), "--wheel", "dual-steel", "--power", "2500", "--out",
                  str(tmp_path / "data"), "--fault", "plc-drop@5h", timeout=60)
    assert out.returncode == 2 and "--fault drills the simulator" in out.stderr

"""Every fault drill as a lab would rehearse it: each ends with run.json's reason naming the fault,
the safe stop (or the PLC's own watchdog) in events.csv, and every sample up to the fault on disk.

The drills run one after another on one simulator in this process (mended and cooled between them,
`rest()`), through the same drill schedule `rig-daq run --sim --fault` uses; two of them go through
that command itself, the simulator in its own processes, for its exit code and its JSON."""

import json

import pandas as pd
import pytest

from drivers.s7 import PlcUnavailable
from plc_sim.drills import DRILLS, DrillError, parse_drill, parse_drills
from rig_daq.protocol import AlpineTest, TestRequest
from rig_daq.rig.simulated import DrillSchedule, simulated_rig
from tests.conftest import rig_daq

FREE_ROLL_H, BRAKING_H = 0.02, 0.3   # a drill at braking+1m: the free roll only has to reach braking
SHORT = ["--free-roll-h", str(FREE_ROLL_H), "--braking-h", str(BRAKING_H)]
THROUGH_THE_CLI = ("plc-drop", "e-stop")   # a servers' fault and a scan loop's, each in its own process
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
OUT_OF_REACH = ("plc-drop", "plc-freeze", "heartbeat-stop")   # the service's heartbeat no longer reaches the PLC


def test_every_drill_kind_has_an_expected_reason():
    assert set(REASONS) == set(DRILLS)


@pytest.fixture(scope="module")
def rig():
    """One simulator (in this process, on the lockstep clock) for every drill of the module, on the
    physical plant (a plant that is not the model: the safety chain must not lean on the model);
    the two drills through the command run on the default, lumped plant."""
    with simulated_rig(wheel="dual-steel", plant="physical") as io:
        yield io


def drilled(io, out, kind):
    """The test `rig-daq run --sim --fault KIND@braking+1m` runs, on the module's simulator, mended first."""
    io.simulator.rest()
    answered = 0
    for _ in range(600):   # the wires read clear of the last test's end, and the PLC answering again
        io.clock.sleep(0.1)    # (after a link drop or a freeze the client reconnects on its own time)
        io.thermocouples.read()
        try:
            io.plc.beat()
            io.plc.read_measurements()
            answered += 1
        except PlcUnavailable:
            answered = 0
        if answered >= 20:
            break
    assert answered >= 20, "the mended simulator's PLC did not answer again"
    spec = f"{kind}@braking+1m"
    drills = parse_drills([spec], FREE_ROLL_H, BRAKING_H)
    return AlpineTest(io, TestRequest("dual-steel", 2500, FREE_ROLL_H, BRAKING_H), out,
                      meta={"source": "simulated", "clock": "simulated", "drills": [spec]},
                      hooks=[DrillSchedule(drills, io.simulator)]).run()


def assert_drilled(meta, folder, kind):
    assert REASONS[kind] in meta["abort_reason"], meta["abort_reason"]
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


# the freeze waits out its read timeouts, ~20 s of real time and little CPU: started beside a long test
@pytest.mark.parametrize("kind", [pytest.param(k, marks=pytest.mark.waits) if k == "plc-freeze" else k
                                  for k in sorted(DRILLS)])
def test_drill_ends_in_the_safe_state_with_its_reason_and_data_on_disk(rig, tmp_path, kind):
    meta = drilled(rig, tmp_path, kind)
    assert meta["outcome"] == "aborted"
    assert_drilled(meta, tmp_path / meta["id"], kind)
    if kind in OUT_OF_REACH:   # the service cannot release the brake: the PLC lets go on its own watchdog
        sim = rig.simulator
        for _ in range(300):   # 30 s more of the rig, nobody writing to the PLC
            rig.clock.sleep(0.1)
        end = sim.snapshot()
        assert end["safe_state"] and end["alarm_watchdog"], end
        assert end["pressure_bar"] < 0.1 and end["braking_power_w"] == 0.0, end


@pytest.mark.parametrize("kind", THROUGH_THE_CLI)
def test_a_drill_through_the_command_exits_3_with_run_json(tmp_path, kind):
    out = rig_daq("run", "--sim", "--wheel", "dual-steel", "--power", "2500", "--out", tmp_path, *SHORT,
                  "--fault", f"{kind}@braking+1m", "--json", "--quiet")
    assert out.returncode == 3, out.stderr[-2000:]
    assert "Traceback" not in out.stderr
    meta = json.loads(out.stdout)
    assert_drilled(meta, tmp_path / meta["id"], kind)


@pytest.mark.parametrize("spec, words", [
    ("melt-down@5h", "unknown fault 'melt-down'"),
    ("plc-drop", "bad time"),
    ("plc-drop@soon", "bad time"),
    ("plc-drop@braking+5", "bad time"),
    ("plc-drop@braking+1h", "after the end of braking"),
])
def test_a_bad_drill_is_refused_with_the_list_and_nothing_is_written(tmp_path, cli, spec, words):
    out = cli("run", "--sim", "--wheel", "dual-steel", "--power", "2500", "--out", tmp_path / "data",
              *SHORT, "--fault", spec)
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


def test_help_lists_every_drill_and_the_limits_from_the_protocol(cli):
    out = cli("run", "--help")
    assert out.returncode == 0
    for kind, (what, _) in DRILLS.items():
        assert kind in out.stdout and what.split()[0] in out.stdout
    assert "the protocol's 300 °C" in out.stdout and "the protocol's 80 °C" in out.stdout


def test_drills_need_the_simulator(tmp_path, cli):
    config = tmp_path / "rig.toml"
    config.write_text("[plc]\nport = 1\n")
    out = cli("run", "--config", config, "--wheel", "dual-steel", "--power", "2500", "--out",
              tmp_path / "data", "--fault", "plc-drop@5h")
    assert out.returncode == 2 and "--fault drills the simulator" in out.stderr

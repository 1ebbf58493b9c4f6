"""The abort paths the drills do not reach, fired through the in-process simulator over the wires:
the start-up checks, the sequence's time-outs, the tyre limit on a short run. Each ends with the
rig in its safe state (brake released, wheel stopped, axle unloaded) and the reason on disk."""

import json

import pandas as pd
import pytest

from rig_daq.protocol import MANUAL_ABORT, AlpineTest, TestRequest
from rig_daq.rig.simulated import simulated_rig


def run(tmp_path, setup=None, free_roll_h=0.1, braking_h=0.1, **request):
    """A short test on the lockstep simulator; ``setup(io, sim)`` runs before it starts."""
    with simulated_rig(wheel="dual-steel") as io:
        if setup is not None:
            setup(io, io.simulator)
        meta = AlpineTest(io, TestRequest("dual-steel", 2500, free_roll_h, braking_h, **request), tmp_path).run()
        plant = io.simulator.plant
        for _ in range(600):                       # the rig left alone for a minute: it stays safe
            io.simulator.advance(0.1)
        assert plant.pressure_bar < 0.1 and plant.braking_power_w == 0.0
        assert plant.speed_kmh < 0.5 and plant.axle_force_n < 500.0
    folder = tmp_path / meta["id"]
    assert json.loads((folder / "run.json").read_text())["abort_reason"] == meta["abort_reason"]
    return meta, folder


def spinning(io, sim):
    """Someone left the drive running at 20 km/h (watchdog off, as on a rig under maintenance)."""
    io.plc.write_parameters(watchdog_timeout_s=0.0)
    io.plc.write_setpoints(speed_kmh=20.0)
    io.plc.write_commands(drive_on=True)
    sim.advance(30.0)


@pytest.mark.parametrize("setup, reason", [
    (lambda io, sim: (sim.drive_fault(), sim.advance(1.0)),
     "check failed: the PLC keeps alarm_drive_fault after a reset"),
    (spinning, "check failed: the rig is already moving (drive on, speed 20.0 km/h"),
    (lambda io, sim: sim.open_thermocouple("bolt"), "check failed: thermocouples not plausible (bolt open_circuit)"),
    (lambda io, sim: sim.loadcell_offline(), "check failed: load cell at 127.0.0.1"),
    (lambda io, sim: sim.stop_camera(), "check failed: no readable camera export within 65 s"),
    (lambda io, sim: sim.leak_hydraulics(1.05), "axle load 20000 N ± 2 % not reached within 180 s"),
    (lambda io, sim: io.plc.write_parameters(speed_ramp_kmh_per_s=0.05),
     "wheel speed 20 km/h ± 0.5 not reached within 180 s"),
])
def test_start_up_and_sequence_aborts_end_safe(tmp_path, setup, reason):
    meta, folder = run(tmp_path, setup)
    assert meta["outcome"] == "aborted" and meta["abort_reason"].startswith(reason), meta["abort_reason"]
    events = pd.read_csv(folder / "events.csv")["message"].tolist()
    assert f"abort: {meta['abort_reason']}" in events and events[-1] == "aborted"
    assert "free-roll" not in events                                   # nothing went further


def test_lowered_tyre_limit_stops_braking(tmp_path):
    meta, folder = run(tmp_path, tyre_limit_c=26.0, braking_h=0.5)
    assert meta["outcome"] == "aborted"
    reason = meta["abort_reason"]
    assert reason.startswith("average tyre temperature 26.") and reason.endswith("above the 26 °C limit")
    thermal = pd.read_csv(folder / "thermal.csv")
    assert thermal["tyre_avg_c"].iloc[-1] > 26.0 >= thermal["tyre_avg_c"].iloc[:-1].max()
    events = pd.read_csv(folder / "events.csv")
    assert events["kind"].eq("limit").any()


def test_a_safe_stop_step_that_cannot_be_confirmed_is_said_so(tmp_path):
    """The proportional valve sticks open mid-braking: the load overshoots, the test stops, and the
    axle cannot be unloaded; events.csv says which step was not confirmed, and the rest go on."""
    def stuck_valve(test):
        if test.phase.value == "braking" and not stuck_valve.done:
            stuck_valve.done = True
            test.io.simulator.leak_hydraulics(-1.2)          # oil in faster than the valve can let it out
    stuck_valve.done = False
    with simulated_rig(wheel="dual-steel") as io:
        meta = AlpineTest(io, TestRequest("dual-steel", 2500, 0.1, 0.1), tmp_path, hooks=[stuck_valve]).run()
        assert io.simulator.plant.pressure_bar < 0.1 and io.simulator.plant.speed_kmh < 0.5
    assert meta["abort_reason"].startswith("axle overload"), meta["abort_reason"]
    events = pd.read_csv(tmp_path / meta["id"] / "events.csv")["message"].tolist()
    assert events[-4:] == ["safe stop: brake released", "safe stop: wheel stopped",
                           "safe stop: axle unloaded not confirmed within 120 s", "aborted"]


@pytest.mark.parametrize("fault, reason", [(lambda sim: sim.drop_s7(), "PLC unreachable for"),
                                           (lambda sim: sim.loadcell_offline(), "load cell silent for"),
                                           (lambda sim: sim.stop_camera(), "camera silent for")])
def test_silent_sources_trip_on_a_clock_that_did_not_start_at_zero(tmp_path, fault, reason):
    """The drivers stamp with the clock; the monitors count in test time: a lab PC's clock is
    never at zero when a test starts."""
    def inject(test):
        if test.phase.value == "braking" and not inject.done:
            inject.done = True
            fault(test.io.simulator)
    inject.done = False
    with simulated_rig(wheel="dual-steel") as io:
        io.clock.sleep(600.0)              # the rig has been on for a while: far longer than any hold
        meta = AlpineTest(io, TestRequest("dual-steel", 2500, 0.05, 0.1), tmp_path, hooks=[inject]).run()
    assert meta["outcome"] == "aborted" and meta["abort_reason"].startswith(reason), meta["abort_reason"]
    assert meta["abort_t_s"] < 0.05 * 3600 + 60 + 75


def test_the_safe_stop_writes_again_when_the_plc_link_drops_and_comes_back(tmp_path):
    """The S7 link drops as the operator aborts and is back 3 s later: the safe stop's first write
    fails, is tried again each second, and the rig still ends with all three confirmations."""
    def drop(test):
        sim = test.io.simulator
        if test.phase.value == "braking" and test.t - test.phase_started >= 30 and drop.at is None:
            drop.at = test.t
            sim.drop_s7()
            test.abort()
        elif drop.at is not None and not drop.back and test.t >= drop.at + 3:
            drop.back = True
            sim.restore_s7()
    drop.at, drop.back = None, False
    with simulated_rig(wheel="dual-steel") as io:
        meta = AlpineTest(io, TestRequest("dual-steel", 2500, 0.1, 0.1), tmp_path, hooks=[drop]).run()
        plant = io.simulator.plant
        assert plant.pressure_bar < 0.1 and plant.speed_kmh < 0.5 and plant.axle_force_n < 500.0
    assert meta["abort_reason"] == MANUAL_ABORT and drop.back
    events = pd.read_csv(tmp_path / meta["id"] / "events.csv")["message"].tolist()
    stop = events[events.index("stopping"):]
    assert stop[1].startswith("safe stop: brake released: the PLC did not take the command"), stop
    assert stop[-4:] == ["safe stop: brake released", "safe stop: wheel stopped", "safe stop: axle unloaded",
                         "aborted"]

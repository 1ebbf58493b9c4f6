"""Each monitor kind on the step clock: trips after its hold time and not before, a glitch does
not trip, a good value resets it; the table arms by phase; reasons show enough digits."""

import math
from dataclasses import replace

import pytest

from rig_daq.acquisition.devices import provided
from rig_daq.config import ProtocolConfig
from rig_daq.protocol import Abort, Phase
from rig_daq.protocol.monitors import Above, Alarm, Condition, Deviation, Frozen, Silent, beyond
from rig_daq.protocol.safety import Safety, WiringError, safety_table, table_markdown
from rig_daq.schema import Limits
from tests.conftest import StepClock


def feed(monitor, clock, values, dt=1.0):
    """Update ``monitor`` with each value, one ``dt`` apart; the time and reason of the first trip."""
    for value in values:
        trip = monitor.update(clock.t, value)
        if trip is not None:
            return clock.t, trip.reason
        clock.sleep(dt)
    return None


def test_above_trips_at_once_without_hold_and_shows_the_digits_that_are_true():
    clock = StepClock()
    brake = Above("brake temperature", 300.0, "°C")
    assert feed(brake, clock, [299.0, 300.0, math.nan, None]) is None      # at the limit, no reading: no trip
    at, reason = feed(brake, clock, [300.04])
    assert at == 4.0 and reason == "brake temperature 300.04 °C above the 300 °C limit"
    assert beyond(80.0001, 80.0) == "80.0001" and beyond(80.4, 80.0) == "80.4" and beyond(79.97, 80.0) == "79.97"


def test_hold_time_a_glitch_does_not_trip_and_a_good_value_resets():
    for monitor, bad, good in [
        (Above("tyre", 80.0, "°C", hold_s=5.0), 81.0, 79.0),
        (Deviation("axle load", 20000.0, 1000.0, "N", hold_s=5.0), 18500.0, 20100.0),
        (Alarm("braking pressure", "at its limit", hold_s=5.0), True, False),
        (Condition("thermocouple shoe", hold_s=5.0), "open circuit", None),
    ]:
        clock = StepClock()
        assert feed(monitor, clock, [bad] * 5 + [good] + [bad] * 5) is None, monitor.name   # 4 s bad, reset, 4 s
        at, reason = feed(monitor, clock, [bad, bad])                                    # bad since t = 6 s
        assert at == 11.0 and reason.endswith("(for 5.0 s)"), (monitor.name, at, reason)
        monitor.reset()
        assert feed(monitor, clock, [bad] * 5) is None


def test_deviation_words():
    clock = StepClock()
    load = Deviation("axle load", 20000.0, 1000.0, "N", hold_s=10.0)
    at, reason = feed(load, clock, [18400.0] * 12)
    assert at == 10.0
    assert reason == "axle load 18400 N, 1600 N below the 20000 N setpoint (tolerance ± 1000 N) (for 10 s)"


def test_frozen_counts_from_the_first_equal_value():
    clock = StepClock()
    scans = Frozen("PLC scan counter", hold_s=3.0, meaning="the PLC program is not running")
    assert feed(scans, clock, [10, 20, 30, 40]) is None                  # counting: fine
    assert feed(scans, clock, [50, 50, 50]) is None                      # 2 s unchanged: not yet
    at, reason = feed(scans, clock, [50])
    assert at == 7.0 and reason == "PLC scan counter unchanged at 50 for 3.0 s: the PLC program is not running"
    assert feed(scans, clock, [60, 60, 60, 70]) is None                  # moving again: reset


def test_silent_counts_from_the_last_arrival():
    clock = StepClock()
    camera = Silent("camera", 60.0, "no readable export")
    last = 0.0
    assert feed(camera, clock, [last] * 61) is None                      # 60 s without: not more than 60
    at, reason = feed(camera, clock, [last])
    assert at == 61.0 and reason == "camera silent for 61 s (no readable export)"
    assert feed(camera, clock, [clock.t] * 5) is None                    # an export arrived


def test_a_negative_hold_is_refused():
    with pytest.raises(ValueError, match="hold time"):
        Alarm("x", "y", hold_s=-1)


def test_the_table_arms_by_phase_and_disarms_while_stopping():
    p = ProtocolConfig()
    safety = Safety(safety_table(p, Limits(300.0, 80.0, False, None), 30.0), provided())
    safety.enter(Phase.CHECKS)
    assert "axle load off 20000 ± 1000 N" not in safety.armed()
    safety.check("plc", 0.0, {"axle_force_n": 0.0})                       # not armed yet: no trip
    safety.enter(Phase.FREE_ROLL)
    assert "axle load off 20000 ± 1000 N" in safety.armed() and "camera silent > 60 s" not in safety.armed()
    with pytest.raises(Abort, match="axle load 0 N, 20000 N below"):
        for t in range(12):
            safety.check("plc", float(t), {"axle_force_n": 0.0})
    safety.enter(Phase.STOPPING)
    assert safety.armed() == []
    safety.check("thermocouples", 0.0, {"shoe_c": 999.0})                # nothing armed while stopping
    markdown = table_markdown(safety.table)
    assert markdown.count("\n") == len(safety.table) + 1
    assert "| brake temperature | brake temperature > 300 °C" in markdown


def test_a_monitor_no_device_feeds_is_refused_when_the_table_is_built():
    """A typo in the table's wiring (a group or a reading no device gives) would disarm a monitor silently."""
    table = safety_table(ProtocolConfig(), Limits(300.0, 80.0, False, None), 30.0)
    brake = next(row for row in table if row.reading == "shoe_c")
    for wrong, said in ((replace(brake, reading="shoe_temp"), "reads thermocouples.shoe_temp"),
                        (replace(brake, group="thermocouple"), "group 'thermocouple', which no device provides")):
        with pytest.raises(WiringError, match=said):
            Safety((*table, wrong), provided())
    safety = Safety(table, provided())
    assert safety.monitor("disk", "free_mb").name == "data disk free space"
    with pytest.raises(KeyError, match="no monitor on disk.free_gb"):
        safety.monitor("disk", "free_gb")

"""Thermocouples: NIST J-type conversion, the CAN module over python-can, channel checks."""

import math
import uuid

import can
import pytest

from drivers.config import CanThermocoupleConfig
from drivers.thermocouples import CanThermocouples, ChannelHealth, HealthLimits, TcSample, TcStatus
from drivers.thermocouples.typej import RangeError, emf_mv, temperature_c
from plc_sim.can_module import CanModuleSender
from tests.conftest import StepClock

# NIST ITS-90 Type J reference table (mV, reference junction at 0 °C), across the whole range.
NIST_J = [(-210, -8.095), (-200, -7.890), (-100, -4.633), (0, 0.000), (100, 5.269), (200, 10.779),
          (300, 16.327), (400, 21.848), (500, 27.393), (600, 33.102), (700, 39.132), (760, 42.919),
          (800, 45.494), (900, 51.877), (1000, 57.953), (1100, 63.792), (1200, 69.553)]


@pytest.mark.parametrize("t_c, mv", NIST_J)
def test_j_type_matches_nist_table(t_c, mv):
    assert emf_mv(t_c) == pytest.approx(mv, abs=0.0005)       # table rounded to 1 µV
    assert temperature_c(mv) == pytest.approx(t_c, abs=0.05)


@pytest.mark.parametrize("hot, cold", [(150.0, 25.0), (300.0, 31.5), (-20.0, 22.0), (1100.0, 40.0)])
def test_cold_junction_compensation_round_trip(hot, cold):
    measured = emf_mv(hot, cold_junction_c=cold)
    assert measured == pytest.approx(emf_mv(hot) - emf_mv(cold), abs=1e-12)
    assert temperature_c(measured, cold_junction_c=cold) == pytest.approx(hot, abs=1e-6)


def test_outside_the_j_range_raises():
    with pytest.raises(RangeError):
        temperature_c(80.0)
    with pytest.raises(RangeError):
        emf_mv(1300.0)


@pytest.fixture
def bus_pair():
    channel = f"rig-{uuid.uuid4().hex[:8]}"
    module_bus = can.Bus(interface="virtual", channel=channel)
    daq_bus = can.Bus(interface="virtual", channel=channel)
    yield module_bus, daq_bus
    module_bus.shutdown()
    daq_bus.shutdown()


def test_documented_example_frame_decodes(bus_pair):
    module_bus, daq_bus = bus_pair
    cfg = CanThermocoupleConfig(channels={"beam": "TL", "shoe": "TR", "bolt": "BL", "spare": "BR"})
    with CanThermocouples(cfg, bus=daq_bus) as tcs:
        module_bus.send(can.Message(arbitration_id=0x001, data=bytes.fromhex("9904600A28198EBE"),
                                    is_extended_id=False))
        got = tcs.read()
    assert got["beam"].temperature_c == 1.0 and got["beam"].status is TcStatus.OK
    assert got["beam"].cold_junction_c == 25.0
    assert got["shoe"].status is TcStatus.COLD_JUNCTION_ERROR
    assert got["bolt"].status is TcStatus.OPEN_CIRCUIT and math.isnan(got["bolt"].temperature_c)
    assert got["spare"].status is TcStatus.OUT_OF_RANGE


def test_high_resolution_frames_win_and_stale_channels_are_flagged(bus_pair):
    module_bus, daq_bus = bus_pair
    clock = StepClock()
    sender = CanModuleSender(module_bus)
    cfg = CanThermocoupleConfig(frame_timeout_s=1.0)
    with CanThermocouples(cfg, bus=daq_bus, clock=clock) as tcs:
        assert all(s.status is TcStatus.STALE for s in tcs.read().values())
        sender.send({"TL": (31.4140625, "ok"), "TR": (187.2578125, "ok"), "BL": (45.0, "open_circuit")}, 24.6)
        got = tcs.read()
        assert got["shoe"].temperature_c == pytest.approx(187.2578125, abs=1e-9)  # not the 1 °C value
        assert got["beam"].temperature_c == pytest.approx(31.4140625, abs=1e-9)
        assert got["bolt"].status is TcStatus.OPEN_CIRCUIT
        assert got["shoe"].cold_junction_c == pytest.approx(24.6, abs=0.016)
        clock.sleep(1.5)
        assert all(s.status is TcStatus.STALE for s in tcs.read().values())
        # a module without high-resolution mode: 1 °C steps
        CanModuleSender(module_bus, high_resolution=False).send({"TR": (200.4, "ok")}, 25.0)
        assert tcs.read()["shoe"].temperature_c == 200.0


def test_bad_frame_is_counted_not_fatal(bus_pair):
    module_bus, daq_bus = bus_pair
    with CanThermocouples(CanThermocoupleConfig(), bus=daq_bus) as tcs:
        module_bus.send(can.Message(arbitration_id=0x002, data=b"\x02", is_extended_id=False))  # short
        module_bus.send(can.Message(arbitration_id=0x123, data=b"\x00" * 8, is_extended_id=False))
        CanModuleSender(module_bus).send({"TL": (30.0, "ok")}, 25.0)
        got = tcs.read()
    assert tcs.bad_frames == 1 and "0x2" in tcs.last_error
    assert tcs.foreign_frames == 1 and tcs.foreign_ids == {0x123}
    assert got["beam"].temperature_c == pytest.approx(30.0)


def test_channel_outside_the_module_is_refused(bus_pair):
    with pytest.raises(ValueError, match="one of TL, TR, BL, BR"):
        CanThermocouples(CanThermocoupleConfig(channels={"beam": 1}), bus=bus_pair[1])


def series(values, dt=0.1, channel="shoe", start=0.0):
    return [TcSample(start + i * dt, channel, v, TcStatus.OK) for i, v in enumerate(values)]


def test_frozen_channel_is_flagged_after_its_time():
    health = ChannelHealth(HealthLimits(frozen_after_s=5.0))
    live = [health.check(s) for s in series([100.0 + 0.05 * math.sin(i) for i in range(200)])]
    assert all(s.ok for s in live)
    stuck = [health.check(s) for s in series([100.0123] * 80, start=20.0)]
    assert all(s.ok for s in stuck[:49])
    assert stuck[-1].status is TcStatus.FROZEN and "unchanged" in stuck[-1].detail


def test_implausible_jump_and_range():
    health = ChannelHealth()
    first = health.check(TcSample(0.0, "beam", 40.0, TcStatus.OK))
    jump = health.check(TcSample(0.1, "beam", 140.0, TcStatus.OK))
    slow = health.check(TcSample(10.0, "beam", 60.0, TcStatus.OK))
    assert first.ok and jump.status is TcStatus.IMPLAUSIBLE and "jumped +100.0" in jump.detail and slow.ok
    assert health.check(TcSample(10.1, "beam", 900.0, TcStatus.OK)).status is TcStatus.IMPLAUSIBLE
    open_tc = TcSample(10.2, "beam", math.nan, TcStatus.OPEN_CIRCUIT)
    assert health.check(open_tc) is open_tc


def test_ni_daqmx_absent_is_a_clear_message():
    from drivers.thermocouples.nidaq import NiDaqUnavailable, NiThermocouples
    try:
        source = NiThermocouples()
    except NiDaqUnavailable as exc:
        assert "rig-daq[ni]" in str(exc) or "NI-DAQmx driver is not installed" in str(exc)
    else:  # a lab PC with NI hardware
        source.close()
        pytest.skip("NI-DAQmx and its driver are present: nothing to refuse")


def test_fast_frame_codec_agrees_with_cantools():
    import random

    from drivers.thermocouples.canmod import FrameCodec, database
    rng = random.Random(5)
    for message in database().messages:
        fast = FrameCodec(message)
        for _ in range(200):
            values = {}
            for s in message.signals:
                count = rng.randint(0, (1 << s.length) - 1)
                values[s.name] = count * s.scale + s.offset
            assert fast.encode(values) == message.encode(values, scaling=True, strict=False)
            data = bytes(rng.randrange(256) for _ in range(8))
            assert fast.decode(data) == pytest.approx(message.decode(data, decode_choices=False))
        with pytest.raises(ValueError, match=f"{len(message.signals)} signals, got 1 values"):
            fast.pack([0.0])


def test_the_ni_source_reports_its_cold_junction_with_every_sample():
    """One DAQmx read is the thermocouples in channel order, then the SCXI-1303's CJC sensor."""
    from drivers.thermocouples.nidaq import samples

    out = samples(("beam", "shoe", "bolt"), [31.5, float("nan"), 2000.0, 22.75], now=5.0)
    assert {n: s.cold_junction_c for n, s in out.items()} == {"beam": 22.75, "shoe": 22.75, "bolt": 22.75}
    assert out["beam"].ok and out["beam"].temperature_c == 31.5
    assert out["shoe"].status is TcStatus.OPEN_CIRCUIT and out["bolt"].status is TcStatus.OUT_OF_RANGE
    assert all(s.t_s == 5.0 for s in out.values())

"""S7 client against a python-snap7 server on 127.0.0.1 hosting the map's DBs."""

import math
import time

import pytest

from drivers.config import PlcConfig, SetpointRanges
from drivers.s7 import COMMANDS, MEASUREMENTS, PARAMETERS, PlcClient, PlcMapError, PlcUnavailable, SetpointOutOfRange
from plc_sim.s7_server import S7Server


def config(port: int, **kw) -> PlcConfig:
    base = dict(host="127.0.0.1", port=port, connect_timeout_s=1.0, read_timeout_s=0.3,
                reconnect_attempts=2, reconnect_delay_s=0.1, reconnect_backoff=2.0)
    base.update(kw)
    return PlcConfig(**base)


@pytest.fixture
def server(port):
    with S7Server(port) as srv:
        yield srv


@pytest.fixture
def plc(server):
    with PlcClient(config(server.port)) as client:
        yield client


def test_map_has_no_overlapping_fields():
    for block in (COMMANDS, PARAMETERS, MEASUREMENTS):
        used = {}
        for f in block.fields:
            spots = [(f.offset, f.bit)] if f.kind == "BOOL" else [(f.offset + i, b) for i in range(f.size)
                                                                    for b in range(8)]
            for spot in spots:
                assert spot not in used, f"DB{block.number}: {f.name} overlaps {used[spot]}"
                used[spot] = f.name


def test_setpoints_and_commands_land_in_the_plc_db(server, plc):
    plc.write_setpoints(speed_kmh=20.0, driving_power_w=3500.0, axle_force_n=20000.0)
    plc.write_commands(drive_on=True, load_on=True)
    plc.write_commands(brake_loop_on=True)
    seen = server.memory.read(COMMANDS)
    assert seen["speed_setpoint_kmh"] == pytest.approx(20.0)
    assert seen["power_setpoint_w"] == pytest.approx(3500.0)
    assert seen["force_setpoint_n"] == pytest.approx(20000.0)
    assert seen["drive_on"] and seen["load_on"] and seen["brake_loop_on"] and not seen["reset"]
    plc.write_commands(load_on=False)
    seen = server.memory.read(COMMANDS)
    assert seen["drive_on"] and not seen["load_on"] and seen["brake_loop_on"]


def test_measurements_in_one_read(server, plc):
    server.memory.write(MEASUREMENTS, {"speed_kmh": 19.97, "driving_power_w": 5012.5, "axle_force_n": 19880.0,
                                "braking_pressure_bar": 1.25, "dcv_state": -1, "alarm_watchdog": True,
                                "scan_count": 123456})
    m = plc.read_measurements()
    assert set(MEASUREMENTS.names) <= set(m)
    assert m["speed_kmh"] == pytest.approx(19.97, abs=1e-5)
    assert m["driving_power_w"] == pytest.approx(5012.5)
    assert m["dcv_state"] == -1 and m["alarm_watchdog"] is True and m["scan_count"] == 123456
    assert math.isfinite(m["t_s"])


def test_parameters_and_heartbeat(server, plc):
    plc.write_parameters(brake_kp=0.0005, ppr_max_bar=3.5, watchdog_timeout_s=2.0)
    seen = server.memory.read(PARAMETERS)
    assert seen["ppr_max_bar"] == pytest.approx(3.5) and seen["watchdog_timeout_s"] == pytest.approx(2.0)
    first = plc.beat()
    second = plc.beat()
    assert second == first + 1 == server.memory.read(COMMANDS)["heartbeat"]
    with pytest.raises(KeyError, match="no field"):
        plc.write_parameters(brake_gain=1.0)


@pytest.mark.parametrize("kwargs, fragment", [
    ({"speed_kmh": 60.0}, "speed_kmh 60 km/h is outside the rig limits [0, 25]"),
    ({"driving_power_w": -1.0}, "driving_power_w -1 W is outside"),
    ({"axle_force_n": float("nan")}, "finite number"),
    ({"speed_kmh": 20.0, "axle_force_n": 90000.0}, "axle_force_n"),
])
def test_out_of_range_setpoint_writes_nothing(server, plc, kwargs, fragment):
    before = bytes(server.memory.areas[COMMANDS.number])
    with pytest.raises(SetpointOutOfRange, match=fragment.replace("[", r"\[")):
        plc.write_setpoints(**kwargs)
    assert bytes(server.memory.areas[COMMANDS.number]) == before


def test_configured_limits_apply(server):
    from drivers.config import Bounds
    limits = SetpointRanges(speed_kmh=Bounds(0.0, 10.0, "km/h"))
    with PlcClient(config(server.port), limits=limits) as plc:
        with pytest.raises(SetpointOutOfRange):
            plc.write_setpoints(speed_kmh=20.0)


def test_unreachable_plc_is_a_clear_error_quickly(port):
    start = time.monotonic()
    with pytest.raises(PlcUnavailable, match=f"127.0.0.1:{port} unreachable"):
        PlcClient(config(port)).connect()
    assert time.monotonic() - start < 2.0


def test_frozen_plc_times_out_and_recovers(server, plc):
    server.freeze()
    start = time.monotonic()
    with pytest.raises(PlcUnavailable, match="did not answer within 0.3 s"):
        plc.read_measurements()
    assert time.monotonic() - start < 1.5  # the socket timeout applied, not snap7's 5 s
    assert not plc.link.connected and plc.link.lost_at is not None
    server.thaw()
    assert plc.read_measurements()["scan_count"] == 0
    assert plc.link.connected and plc.link.regained_at is not None


def test_reconnects_after_server_restart_and_records_the_gap(server, plc):
    plc.read_measurements()
    server.stop()
    with pytest.raises(PlcUnavailable):
        for _ in range(3):  # snap7 may still serve a read or two from the closing socket
            plc.read_measurements()
    lost = plc.link.lost_at
    assert lost is not None
    with pytest.raises(PlcUnavailable, match="down"):
        plc.read_measurements()
    server.start()
    server.memory.write(MEASUREMENTS, {"speed_kmh": 12.0})
    assert plc.read_measurements()["speed_kmh"] == pytest.approx(12.0)
    outage = plc.link.outages[-1]
    assert outage.lost_at == lost and outage.regained_at > lost and plc.link.connected
    # the receive timeout survives the reconnect
    assert plc._client.connection.socket.gettimeout() == pytest.approx(0.3)


def test_missing_db_is_a_map_error(port):
    from drivers.s7.dbmap import DataBlock, Field
    small = DataBlock(12, "RIG_ACT", "plc", (Field("speed_kmh", 0, "REAL", "km/h", ""),))
    with S7Server(port, blocks=(COMMANDS, small)):
        with PlcClient(config(port)) as plc:
            with pytest.raises(PlcMapError, match="DB12 of at least 38 bytes, not optimised"):
                plc.read_measurements()
            with pytest.raises(PlcMapError, match="DB11"):
                plc.write_parameters(brake_kp=1.0)


def test_block_codec_agrees_with_snap7_util_field_by_field():
    import random

    rng = random.Random(4)
    for block in (COMMANDS, PARAMETERS, MEASUREMENTS):
        values = {}
        for f in block.fields:
            values[f.name] = {"REAL": rng.uniform(-1e4, 1e4), "INT": rng.randint(-32768, 32767),
                              "UINT": rng.randint(0, 65535), "DINT": rng.randint(-2**31, 2**31 - 1),
                              "UDINT": rng.randint(0, 2**32 - 1), "BOOL": rng.random() < 0.5}[f.kind]
        fast = block.encode(values)
        slow = bytearray(block.size)
        for f in block.fields:
            f.set(slow, values[f.name])
        assert fast == slow
        decoded = block.decode(bytes(fast))
        for f in block.fields:
            assert decoded[f.name] == pytest.approx(f.get(slow)), f.name
        partial = block.encode({block.fields[-1].name: values[block.fields[-1].name]}, bytearray(fast))
        assert partial == fast

"""WP231 load cell: pymodbus client against a pymodbus server on 127.0.0.1."""

import math

import pytest

from drivers.config import LoadCellConfig
from drivers.loadcell import LoadCell, decode_force_n, encode_force_n
from plc_sim.modbus_server import LoadCellServer


@pytest.mark.parametrize("data_type, word_order, scale", [
    ("float32", "big", 9.80665), ("float32", "little", 1.0), ("int32", "big", 0.1), ("uint16", "big", 10.0),
])
def test_register_codec_round_trip(data_type, word_order, scale):
    cfg = LoadCellConfig(data_type=data_type, word_order=word_order, scale=scale)
    regs = encode_force_n(cfg, 20010.0)
    assert all(0 <= r <= 0xFFFF for r in regs)
    tolerance = 1e-3 if data_type == "float32" else scale / 2   # float32 rounding, or one count
    assert decode_force_n(cfg, regs) == pytest.approx(20010.0, abs=tolerance)


@pytest.mark.parametrize("data_type, word_order, register_type", [
    ("float32", "big", "holding"), ("int32", "little", "input"),
])
def test_reads_force_at_the_configured_register(port, data_type, word_order, register_type):
    cfg = LoadCellConfig(port=port, register=40, data_type=data_type, word_order=word_order,
                         register_type=register_type, scale=9.80665 if data_type == "float32" else 1.0, timeout_s=0.5)
    with LoadCellServer(cfg) as server, LoadCell(cfg) as cell:
        server.set_force_n(19876.5)
        sample = cell.read()
        assert sample.ok and cell.online
        assert sample.force_n == pytest.approx(19876.5, abs=0.6)


def test_wrong_register_map_is_reported_not_fatal(port):
    served = LoadCellConfig(port=port, register=10)
    with LoadCellServer(served):
        wrong = LoadCellConfig(port=port, register=9000, timeout_s=0.5)
        with LoadCell(wrong) as cell:
            sample = cell.read()
    assert not sample.ok and math.isnan(sample.force_n)
    assert "register 9000" in sample.error and "register map" in sample.error


def test_offline_then_back(port):
    cfg = LoadCellConfig(port=port, timeout_s=0.5)
    server = LoadCellServer(cfg).start()
    try:
        with LoadCell(cfg) as cell:
            server.set_force_n(20000.0)
            assert cell.read().ok
            server.stop()
            samples = [cell.read() for _ in range(3)]
            assert not samples[-1].ok and not cell.online and cell.lost_at is not None
            assert f"127.0.0.1:{port}" in samples[-1].error
            server.start()
            server.set_force_n(18000.0)
            back = cell.read()
            assert back.ok and back.force_n == pytest.approx(18000.0, rel=1e-6) and cell.lost_at is None
    finally:
        server.close()


def test_bad_config_is_refused():
    with pytest.raises(ValueError, match="data_type"):
        LoadCell(LoadCellConfig(data_type="float16"))
    with pytest.raises(ValueError, match="register_type"):
        LoadCell(LoadCellConfig(register_type="coil"))


def test_silent_device_times_out(port):
    """A TCP peer that accepts and never answers: the read gives up within the timeout."""
    import socket
    import time
    listener = socket.socket()
    listener.bind(("127.0.0.1", port))
    listener.listen()
    try:
        with LoadCell(LoadCellConfig(port=port, timeout_s=0.3)) as cell:
            start = time.monotonic()
            sample = cell.read()
            assert time.monotonic() - start < 2.0
        assert not sample.ok and "connection lost" in sample.error
    finally:
        listener.close()

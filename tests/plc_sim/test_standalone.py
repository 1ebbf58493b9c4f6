"""`python -m plc_sim` as a separate process, reached over its real sockets; and the clocks."""

import subprocess
import sys
import time

import pytest

from drivers.config import LoadCellConfig, PlcConfig
from drivers.loadcell import LoadCell
from drivers.s7 import PlcClient, PlcUnavailable
from plc_sim.clock import ScaledClock, SimClock
from tests.conftest import free_port

from .conftest import make_rig


@pytest.mark.waits   # the standalone simulator in real time: ~6 s, little CPU
def test_standalone_simulator_serves_s7_and_modbus(tmp_path):
    s7_port, modbus_port = free_port(), free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "plc_sim", "--wheel", "single-steel", "--s7-port", str(s7_port),
         "--modbus-port", str(modbus_port), "--export-dir", str(tmp_path), "--camera-size", "160x120",
         "--speed", "4", "--status-every", "0.5"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                plc = PlcClient(PlcConfig(port=s7_port, read_timeout_s=1.0)).connect()
                break
            except PlcUnavailable:
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise
                time.sleep(0.2)
        with plc:
            plc.write_setpoints(speed_kmh=20.0, axle_force_n=20000.0)
            plc.write_commands(drive_on=True, load_on=True)
            end = time.monotonic() + 30
            m = plc.read_measurements()
            # "running" means within the drive's 0.5 km/h band: wait until the ramp has settled too
            while time.monotonic() < end and not (m["drive_running"] and m["axle_force_n"] > 19000
                                                  and abs(m["speed_kmh"] - 20.0) < 0.3):
                plc.beat()               # every 0.1 s real = 0.4 s simulated: well inside the 2 s watchdog
                time.sleep(0.1)
                m = plc.read_measurements()
            assert m["drive_running"] and m["speed_kmh"] == pytest.approx(20.0, abs=0.3)
            assert not m["safe_state"]
            with LoadCell(LoadCellConfig(port=modbus_port)) as cell:
                assert cell.read().force_n > 15000
        assert list(tmp_path.glob("IR_*.jpg"))
    finally:
        proc.terminate()
        out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert "single-steel rig (lumped plant) at 4× real time" in out and "t=" in out


def test_the_rig_toml_it_writes_passes_rig_daqs_check(tmp_path):
    """README's demo: `python -m plc_sim … --rig-toml rig.toml`, then `rig-daq check --config rig.toml`."""
    toml = tmp_path / "rig.toml"
    refused = subprocess.run([sys.executable, "-m", "plc_sim", "--rig-toml", str(toml)], capture_output=True,
                             text=True, timeout=60)
    assert refused.returncode == 2 and "--can-interface socketcand" in refused.stderr and not toml.exists()
    proc = subprocess.Popen([sys.executable, "-m", "plc_sim", "--s7-port", str(free_port()), "--modbus-port",
                             str(free_port()), "--export-dir", str(tmp_path / "camera"), "--camera-size", "160x120",
                             "--can-interface", "socketcand", "--can-channel", str(free_port()), "--speed", "60",
                             "--rig-toml", str(toml)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for line in proc.stdout:
            if "wrote" in line:
                break
        assert toml.exists(), proc.stderr.read() if proc.poll() is not None else "no rig.toml"
        deadline = time.monotonic() + 30
        while not list((tmp_path / "camera").glob("IR_*.jpg")):   # the first export
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.1)
        check = subprocess.run([sys.executable, "-m", "rig_daq", "check", "--config", str(toml), "--seconds", "1",
                                "--data-dir", str(tmp_path / "runs")], capture_output=True, text=True, timeout=120)
        assert check.returncode == 0, check.stdout + check.stderr
        assert check.stdout.count("✓") == 6   # the five devices and the wheel cold enough to start
    finally:
        proc.terminate()
        proc.communicate(timeout=20)


def test_lockstep_clock_advances_exactly(sim_config):
    with make_rig(sim_config) as rig:
        clock = SimClock(rig)
        clock.sleep(12.34)
        assert clock.now() == pytest.approx(12.34)
        assert rig.plc.scan_count == 124    # 123 full scans and the remainder


def test_scaled_clock_runs_at_its_speed(sim_config):
    with make_rig(sim_config) as rig:
        clock = ScaledClock(rig, speed=50.0).start()
        try:
            start_real, start_sim = time.monotonic(), clock.now()
            clock.sleep(20.0)                           # 0.4 s of real time
            ratio = (clock.now() - start_sim) / (time.monotonic() - start_real)
        finally:
            clock.stop()
    assert 35 < ratio < 55
    with pytest.raises(ValueError):
        ScaledClock(rig, speed=0)


def test_socketcand_carries_thermocouple_frames_to_python_can(sim_config):
    import dataclasses

    from drivers.thermocouples import CanThermocouples, TcStatus

    port = free_port()
    with make_rig(sim_config, can_interface="socketcand", can_channel=str(port)) as rig:
        cfg = dataclasses.replace(sim_config.can_thermocouples, interface="socketcand", channel="can0",
                                  options={"host": "127.0.0.1", "port": port})
        with CanThermocouples(cfg) as tcs:
            deadline = time.monotonic() + 10
            while True:   # until the frames of a scan reach the reader (after the server's greeting)
                rig.advance(0.1)
                got = tcs.read()
                if {s.status for s in got.values()} == {TcStatus.OK} or time.monotonic() > deadline:
                    break
                time.sleep(0.01)
        assert {s.status for s in got.values()} == {TcStatus.OK}
        assert got["shoe"].temperature_c == pytest.approx(25.0, abs=3.0)
    with pytest.raises(OSError, match="cannot open CAN bus"):
        CanThermocouples(dataclasses.replace(cfg, interface="no-such-interface"))


@pytest.mark.parametrize("process", [False, True])   # the first port asked: the PLC's, or socketcand's
def test_a_port_taken_between_asking_and_binding_is_asked_again(monkeypatch, process):
    """free_port() is free when asked; another process (the suite's other worker) may bind it first.
    The harness then starts the simulator again on fresh ports (it failed a CI run once)."""
    import socket

    from plc_sim import harness

    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen()
    ports = iter([taken.getsockname()[1]])
    real = harness.free_port
    monkeypatch.setattr(harness, "free_port", lambda: next(ports, None) or real())
    try:
        with harness.simulator(wheel="dual-steel", process=process) as sim:
            used = (sim.wires.plc.port, sim.wires.loadcell.port, sim.wires.can_thermocouples.options.get("port"))
            assert taken.getsockname()[1] not in used
            with PlcClient(sim.wires.plc) as plc:
                assert "speed_kmh" in plc.read_measurements()
    finally:
        taken.close()

"""The simulated rig over its real wires: loops settle, the watchdog fires, every fault shows."""

import math
import os

import pytest

from drivers.camera import read_flir_jpeg_flyr
from drivers.camera.regions import TyreGeometry, tyre_statistics
from drivers.camera.watcher import ExportWatcher
from drivers.loadcell import LoadCell
from drivers.s7 import PlcUnavailable
from drivers.thermocouples import ChannelHealth, HealthLimits, TcStatus
from tests.conftest import unavailable

from .conftest import run, spin_up, start_braking


def test_loops_settle_over_snap7(rig, plc, clock):
    setpoint = start_braking(clock, plc)
    samples = []
    for _ in range(60):
        run(clock, plc, 1)
        samples.append(plc.read_measurements())
    mean_power = sum(s["driving_power_w"] for s in samples) / len(samples)
    mean_force = sum(s["axle_force_n"] for s in samples) / len(samples)
    assert abs(mean_power - setpoint) < 0.02 * setpoint
    assert abs(mean_force - 20000.0) < 0.02 * 20000.0
    last = samples[-1]
    assert last["drive_running"] and last["load_active"] and last["brake_loop_active"]
    assert last["speed_kmh"] == pytest.approx(20.0, abs=0.2)
    assert 0.3 < last["braking_pressure_bar"] < 3.5 and not last["alarm_ppr_saturated"]
    assert rig.plant.braking_power_w == pytest.approx(2500.0, rel=0.05)
    assert last["motor_torque_nm"] > 0 and last["scan_count"] == rig.plc.scan_count


def test_other_wires_carry_the_plant(rig, plc, clock, sim_config, thermocouples):
    spin_up(clock, plc)
    with LoadCell(sim_config.loadcell, clock=clock) as cell:
        sample = cell.read()
    assert sample.ok and sample.force_n == pytest.approx(20000.0, rel=0.02)
    readings = thermocouples.read()
    assert {s.status for s in readings.values()} == {TcStatus.OK}
    truth = rig.thermocouples.true_c(rig.plant)
    for name, s in readings.items():
        assert abs(s.temperature_c - truth[name]) < 2.2 + 0.5, name     # rated accuracy + noise
    assert rig.last_export is not None


def test_watchdog_releases_brake_and_unloads_when_heartbeat_stops(rig, plc, clock):
    start_braking(clock, plc)
    assert rig.plant.braking_power_w > 2000
    plc.beat()                                             # the last heartbeat
    clock.sleep(1.5)
    assert not plc.read_measurements()["safe_state"]       # within the 2 s timeout
    clock.sleep(1.0)
    m = plc.read_measurements()
    assert m["safe_state"] and m["alarm_watchdog"] and not m["brake_loop_active"] and m["ppr_command_bar"] == 0
    clock.sleep(30)
    m = plc.read_measurements()
    assert m["braking_pressure_bar"] < 0.05 and rig.plant.braking_power_w == 0.0
    assert m["axle_force_n"] < 200.0 and m["dcv_state"] in (-1, 0)
    # the service comes back: heartbeat, then reset acknowledges
    plc.beat()
    plc.write_commands(reset=True)
    run(clock, plc, 1)
    plc.write_commands(reset=False)
    run(clock, plc, 1)
    m = plc.read_measurements()
    assert not m["safe_state"] and not m["alarm_watchdog"]


def test_heartbeat_fault_trips_even_while_the_service_beats(rig, plc, clock):
    spin_up(clock, plc)
    rig.stop_heartbeat()
    run(clock, plc, 3)
    assert plc.read_measurements()["alarm_watchdog"]


def test_dropped_and_frozen_s7_link(rig, plc, clock):
    spin_up(clock, plc, seconds=5)
    rig.drop_s7()
    with pytest.raises(PlcUnavailable):
        for _ in range(3):
            plc.read_measurements()
    rig.restore_s7()
    assert plc.read_measurements()["speed_kmh"] > 0
    rig.freeze_s7()
    with pytest.raises(PlcUnavailable, match="did not answer"):
        plc.read_measurements()
    rig.thaw_s7()
    assert plc.read_measurements()["drive_running"] is not None


def test_open_and_frozen_thermocouples_on_can(rig, plc, clock, thermocouples):
    spin_up(clock, plc, seconds=5)
    rig.open_thermocouple("shoe")
    clock.sleep(0.2)
    got = thermocouples.read()
    assert got["shoe"].status is TcStatus.OPEN_CIRCUIT and got["beam"].ok
    rig.freeze_thermocouple("beam")
    health = ChannelHealth(HealthLimits(frozen_after_s=10.0))
    statuses = []
    for _ in range(150):
        clock.sleep(0.1)
        statuses.append(health.check(thermocouples.read()["beam"]).status)
    assert statuses[50] is TcStatus.OK and statuses[-1] is TcStatus.FROZEN


def test_camera_stops(rig, plc, clock, sim_config):
    watcher = ExportWatcher(sim_config.camera, clock=clock)
    run(clock, plc, 60, beat=False)
    assert len(watcher.poll()) >= 2 and not watcher.stalled()
    rig.stop_camera()
    run(clock, plc, 61, beat=False)
    assert watcher.poll() == [] and watcher.stalled()


def test_loadcell_offline(rig, plc, clock, sim_config):
    with LoadCell(sim_config.loadcell, clock=clock) as cell:
        assert cell.read().ok
        rig.loadcell_offline()
        sample = cell.read()
        assert not sample.ok and math.isnan(sample.force_n)
        rig.loadcell_online()
        clock.sleep(1.0)
        assert cell.read().ok


def test_saturated_ppr_raises_its_alarm(rig, plc, clock):
    rig.saturate_ppr(0.5)
    setpoint = start_braking(clock, plc, seconds=60)
    m = plc.read_measurements()
    assert m["alarm_ppr_saturated"] and m["ppr_command_bar"] == pytest.approx(0.5)
    assert m["driving_power_w"] < setpoint - 1000


def test_images_decode_with_flyr_to_what_the_plant_wrote(rig, plc, clock, sim_config):
    start_braking(clock, plc, seconds=1200)
    path, _, targets = rig.last_export
    image = read_flir_jpeg_flyr(path)
    stats = tyre_statistics(image.celsius, TyreGeometry.from_config(sim_config.camera))
    for key, value in targets.items():
        assert stats[key] == pytest.approx(value, abs=0.1), key
    assert targets["tyre_max_c"] > rig.plant.thermal._max_tyre_base_c + 0.5   # A1 rises under braking (spec §5)


def test_hydraulic_leak_drifts_the_load_off_and_a_spike_trips_the_overload(rig, plc, clock):
    spin_up(clock, plc)
    rig.leak_hydraulics(1.05)
    run(clock, plc, 20)
    assert plc.read_measurements()["axle_force_n"] < 20000 - 2000              # the pump cannot keep up
    rig.plant.leak_m_per_s = 0.0
    run(clock, plc, 60)
    rig.spike_load(8000.0)
    run(clock, plc, 2)
    m = plc.read_measurements()
    assert m["alarm_overload"] and m["safe_state"] and not m["alarm_watchdog"]
    run(clock, plc, 30)
    assert rig.plant.axle_force_n < 500                                          # the PLC unloaded on its own


def test_drive_fault_sets_its_bit_and_the_drive_coasts_down(rig, plc, clock):
    start_braking(clock, plc, seconds=30)
    rig.drive_fault()
    run(clock, plc, 1)
    assert plc.read_measurements()["alarm_drive_fault"]
    run(clock, plc, 30)
    m = plc.read_measurements()
    assert m["speed_kmh"] == 0.0 and rig.plant.braking_power_w == 0.0 and not m["drive_running"]


def test_emergency_stop_and_plc_stop(rig, plc, clock):
    spin_up(clock, plc)
    rig.press_estop()
    run(clock, plc, 1)
    m = plc.read_measurements()
    assert m["safe_state"] and not (m["alarm_watchdog"] or m["alarm_overload"] or m["alarm_drive_fault"])
    rig.plc.faults.estop = False
    plc.write_commands(reset=True)
    run(clock, plc, 1)
    plc.write_commands(reset=False)
    start_braking(clock, plc, seconds=30)
    rig.stop_plc()
    frozen = plc.read_measurements()["scan_count"]
    run(clock, plc, 20)
    assert plc.read_measurements()["scan_count"] == frozen                      # DB12 no longer updated
    assert rig.plant.pressure_bar < 0.1 and rig.plant.speed_kmh < 5.0           # outputs at their STOP values


def test_thermocouple_jump_and_corrupt_exports(rig, plc, clock, thermocouples, sim_config):
    run(clock, plc, 2)
    before = thermocouples.read()["shoe"].temperature_c
    rig.jump_thermocouple("shoe", 40.0)
    run(clock, plc, 1)
    assert thermocouples.read()["shoe"].temperature_c == pytest.approx(before + 40.0, abs=0.5)
    watcher = ExportWatcher(sim_config.camera, clock=clock)
    watcher.poll()
    rig.corrupt_camera()
    run(clock, plc, 61)
    assert watcher.poll() == []                                                  # no end-of-image marker: wait
    exports = watcher.poll()                                                     # size unchanged: read, and fail
    assert exports and all(not e.ok and "IR_" in e.error for e in exports)       # skipped, with the file named
    assert watcher.stalled()                                                     # corrupt exports count as silence


def listening_addresses(port):
    """IPv4 addresses listening on ``port``, from the kernel's own table (Linux)."""
    found = set()
    for line in open("/proc/net/tcp").read().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        address, hex_port = local.split(":")
        if state == "0A" and int(hex_port, 16) == port:   # 0A: LISTEN
            found.add(".".join(str(b) for b in reversed(bytes.fromhex(address))))
    return found


def test_the_simulators_servers_listen_on_loopback_only(rig):
    if not os.path.exists("/proc/net/tcp"):
        unavailable("reads Linux's /proc/net/tcp")
    assert listening_addresses(rig.config.plc.port) == {"127.0.0.1"}            # S7 (snap7 alone binds 0.0.0.0)
    assert listening_addresses(rig.config.loadcell.port) == {"127.0.0.1"}       # Modbus

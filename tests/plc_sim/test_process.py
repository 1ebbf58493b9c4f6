"""The simulator in processes of its own: shared PLC memory, the clock that keeps the service and
the scan loop in step, exact reads at whole seconds, faults across the process boundary."""

import json
import threading
import time

import pandas as pd
import psutil
import pytest
import snap7

from drivers.config import LoadCellConfig
from drivers.loadcell import LoadCell
from drivers.s7.dbmap import COMMANDS, MEASUREMENTS
from plc_sim.child import SimulatorGone
from plc_sim.modbus_server import LoadCellServer
from plc_sim.s7_server import S7Server
from plc_sim.shared import SharedMemory
from rig_daq.protocol import AlpineTest, TestRequest
from rig_daq.rig.simulated import simulated_rig
from tests.conftest import free_port


def test_s7_server_serves_shared_memory_written_elsewhere(tmp_path):
    path = tmp_path / "memory"
    served, scan_side = SharedMemory.create(path), SharedMemory(path)
    port = free_port()
    try:
        with S7Server(port, memory=served):
            scan_side.write(MEASUREMENTS, {"driving_power_w": 2512.5, "safe_state": True})
            client = snap7.Client()
            client.connect("127.0.0.1", 0, 1, port)
            try:
                got = MEASUREMENTS.decode(client.db_read(MEASUREMENTS.number, 0, MEASUREMENTS.size))
                assert got["driving_power_w"] == 2512.5 and got["safe_state"] is True
                heartbeat = COMMANDS.field("heartbeat")
                client.db_write(COMMANDS.number, heartbeat.offset, heartbeat.pack(7))
                assert scan_side.read(COMMANDS)["heartbeat"] == 7        # the write landed in the shared file
            finally:
                client.disconnect()
    finally:
        scan_side.close()
        served.close()


def test_area_lock_excludes_the_other_mapping(tmp_path):
    path = tmp_path / "memory"
    one, other = SharedMemory.create(path), SharedMemory(path)
    entered = threading.Event()
    try:
        with one.lock.held():
            thread = threading.Thread(target=lambda: (other.lock.acquire(), entered.set(), other.lock.release()))
            thread.start()
            time.sleep(0.2)
            assert not entered.is_set()                                 # held by the other open file
        thread.join(timeout=2)
        assert entered.is_set()
    finally:
        one.close()
        other.close()


def test_loadcell_server_reads_its_force_from_a_source(tmp_path):
    memory = SharedMemory.create(tmp_path / "memory")
    config = LoadCellConfig(port=free_port(), timeout_s=0.5)
    try:
        with LoadCellServer(config, force_source=lambda: memory.force_n), LoadCell(config) as cell:
            memory.set_force_n(19876.5)
            assert cell.read().force_n == pytest.approx(19876.5, abs=0.01)
            memory.set_force_n(20100.0)
            assert cell.read().force_n == pytest.approx(20100.0, abs=0.01)
    finally:
        memory.close()


def test_reads_at_whole_seconds_see_that_second_although_the_scan_loop_runs_ahead():
    with simulated_rig(wheel="dual-steel", process=True) as io:
        clock, plc = io.clock, io.plc
        plc.write_setpoints(axle_force_n=20000.0)
        plc.write_commands(load_on=True)
        ahead = []
        for second in range(1, 31):
            for _ in range(10):
                clock.sleep(0.1)
            deadline = time.monotonic() + 2.0            # give the scan loop the time to run ahead, even on
            while io.simulator.t_s - clock.now() < 0.5 and time.monotonic() < deadline:   # a busy machine
                time.sleep(0.001)
            m = plc.read_measurements()
            assert m["scan_count"] == 10 * second                      # DB12 of exactly this second
            ahead.append(io.simulator.t_s - clock.now())
            plc.beat()
        assert max(ahead) > 0.15                                       # it did run ahead meanwhile
        assert io.simulator.snapshot()["axle_force_n"] > 5000          # and the writes reached it


def test_each_read_sees_the_frames_stamped_up_to_it_though_scans_are_sent_in_one_write():
    with simulated_rig(wheel="dual-steel", process=True) as io:
        clock, tcs = io.clock, io.thermocouples
        before = tcs.frames
        for tick in range(1, 201):
            clock.sleep(0.1)
            readings = tcs.read()
            assert tcs.frames - before == 2 * tick            # both frames of every scan up to now, none later
            assert [s.t_s for s in readings.values()] == pytest.approx([clock.now()] * len(readings))
        work = io.simulator.scan_work()
        assert work["scans"] >= 200 and work["busy_s"] > 0


def _cpu_s(pid: int) -> float:
    return sum(psutil.Process(pid).cpu_times()[:2])   # user + system


def test_a_scan_loop_whose_clock_stands_still_sleeps_until_the_service_moves_it():
    """Between two tests, or while the service is stalled, the scan loop stops its 0.2 ms naps (~14 %
    of a core): once the clock has stood still ~25 ms it sleeps until the service's next tick wakes it."""
    with simulated_rig(wheel="dual-steel", process=True) as io:
        clock, scan_loop = io.clock, io.simulator
        for _ in range(20):
            clock.sleep(0.1)
        deadline = time.monotonic() + 10
        while not scan_loop.times[2]:   # the flag the service's clock looks at: asleep until woken
            assert time.monotonic() < deadline, "the scan loop never slept until woken"
            time.sleep(0.005)
        pid, window_s = scan_loop.pids()["scan loop"], 0.5
        before = _cpu_s(pid)
        time.sleep(window_s)              # the window its CPU is measured over, the clock standing still
        assert _cpu_s(pid) - before < 0.03, _cpu_s(pid) - before     # its naps: ~0.07 CPU-s in 0.5 s
        for tick in range(1, 21):
            clock.sleep(0.1)              # the first wakes it; every tick finds its scans done
            assert scan_loop.t_s >= clock.now() - 1e-9 and not scan_loop.times[2], tick
        assert io.plc.read_measurements()["scan_count"] == 40           # DB12 of exactly second 4


def test_a_camera_export_is_in_the_folder_when_the_service_clock_reaches_it_not_a_lead_early():
    """The scan loop runs up to its lead ahead of the service, but not through the scan that writes
    an export: the service never sees an image before its time (exports at 0.1 s, then every 2 s)."""
    with simulated_rig(wheel="dual-steel", process=True, camera_interval_s=2.0) as io:
        clock, folder, scan_loop = io.clock, io.camera.directory, io.simulator
        leads = []
        for _ in range(100):
            clock.sleep(0.1)
            deadline = time.monotonic() + 0.02   # the scan loop's time to run ahead as far as it may
            while scan_loop.t_s < clock.now() + 0.7 and time.monotonic() < deadline:
                time.sleep(0.0005)
            leads.append(scan_loop.t_s - clock.now())
            due = 1 + int((clock.now() + 1e-9) // 2.0)
            assert len(list(folder.glob("IR_*.jpg"))) == due, (clock.now(), scan_loop.t_s)
        assert max(leads) > 0.65 and min(leads) < 0.15   # it ran ahead, and waited before each export


def test_a_port_taken_before_the_simulator_binds_it_is_tried_again_with_fresh_ports(monkeypatch):
    """A free port is free when asked; another process may bind it first. pymodbus then says only
    "Could not start listen": the harness knows those words too, and starts again on fresh ports."""
    import socket

    import plc_sim.harness as harness

    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen()
    ports = iter([free_port(), free_port(), taken.getsockname()[1]])   # CAN, S7, then the load cell's
    monkeypatch.setattr(harness, "free_port", lambda: next(ports, None) or free_port())
    try:
        with simulated_rig(wheel="dual-steel", process=True) as io:
            assert io.config.loadcell.port != taken.getsockname()[1]
            assert io.loadcell.read().ok                 # the second start's servers answer
    finally:
        taken.close()


def test_socketcand_server_holds_corked_frames_until_flush():
    import can

    from plc_sim.socketcand import SocketcandServer

    port = free_port()
    server = SocketcandServer(port)
    bus = can.Bus(interface="socketcand", host="127.0.0.1", port=port, channel="can0")
    try:
        assert server.wait_for_clients(1, timeout_s=5)
        server.cork()
        for n in range(3):
            server.send(can.Message(arbitration_id=0x101 + n, data=bytes([n] * 8), is_extended_id=False,
                                    timestamp=1.0 + n))
        server.send_payload(0x104, bytes([3] * 8), 4.0)        # the scan loop's way: id and data, no Message
        assert bus.recv(timeout=0.2) is None                   # held
        server.flush()
        got = [bus.recv(timeout=2.0) for _ in range(4)]
        assert [(m.arbitration_id, bytes(m.data), m.timestamp, m.is_extended_id) for m in got] == \
            [(0x101 + n, bytes([n] * 8), 1.0 + n, False) for n in range(4)]
        server.send(can.Message(arbitration_id=0x7FF, data=bytes(8), is_extended_id=False, timestamp=9.0))
        assert bus.recv(timeout=2.0).arbitration_id == 0x7FF   # not corked any more: sent at once
    finally:
        bus.shutdown()
        server.shutdown()


def run_remote(tmp_path, inject=None, free_roll_h=0.05, braking_h=0.1):
    with simulated_rig(wheel="dual-steel", process=True) as io:
        test = AlpineTest(io, TestRequest("dual-steel", 2500, free_roll_h, braking_h), tmp_path)
        if inject is not None:
            test.progress = lambda status: inject(test, io.simulator)
        meta = test.run()
        return meta, tmp_path / meta["id"], io.simulator.snapshot()


def test_short_test_completes_with_complete_files(tmp_path):
    meta, folder, state = run_remote(tmp_path)
    assert meta["outcome"] == "completed", meta["abort_reason"]
    tcs, plc = pd.read_csv(folder / "thermocouples.csv"), pd.read_csv(folder / "plc.csv")
    duration = tcs["t_s"].iloc[-1]
    assert len(tcs) == pytest.approx(duration * 10, abs=5) and tcs["t_s"].diff().max() < 0.11
    assert (tcs[["beam_status", "shoe_status", "bolt_status"]] == "ok").all().all()
    braking = plc.loc[plc["phase"] == "braking", "braking_power_w"]
    assert braking.iloc[60:].mean() == pytest.approx(2500, abs=60)
    assert state["speed_kmh"] < 0.5 and state["axle_force_n"] < 500 and state["pressure_bar"] < 0.1


def once_braking_for(seconds, fault):
    done = []

    def inject(test, sim):
        if test.phase.value == "braking" and test.t - test.phase_started >= seconds and not done:
            done.append(True)
            fault(sim)
    return inject


@pytest.mark.parametrize("fault, reason", [
    (lambda sim: sim.drop_s7(), "PLC unreachable"),                      # in the servers' process
    (lambda sim: sim.open_thermocouple("shoe"), "thermocouple shoe: open circuit"),   # in the scan loop's
])
def test_faults_across_the_process_boundary_end_in_the_safe_state(tmp_path, fault, reason):
    meta, folder, state = run_remote(tmp_path, once_braking_for(60, fault), braking_h=0.2)
    assert meta["outcome"] == "aborted" and reason in meta["abort_reason"], meta["abort_reason"]
    assert json.loads((folder / "run.json").read_text())["abort_reason"] == meta["abort_reason"]
    assert pd.read_csv(folder / "plc.csv")["t_s"].iloc[-1] >= 0.05 * 3600 + 55
    if reason == "PLC unreachable":
        assert state["safe_state"] and state["alarm_watchdog"]          # the PLC let go on its watchdog
    assert state["braking_power_w"] == 0.0


def test_a_dead_scan_loop_is_an_error_not_a_hang(tmp_path):
    with simulated_rig(wheel="dual-steel", process=True) as io:
        io.simulator._sim.process.kill()
        with pytest.raises(SimulatorGone, match="simulator"):
            for _ in range(100):
                io.clock.sleep(1.0)


def test_the_simulator_dying_mid_test_aborts_the_run_and_closes_its_files(tmp_path):
    def kill(test, sim):
        if test.phase.value == "free-roll" and test.t - test.phase_started >= 30:
            sim._sim.process.kill()

    with simulated_rig(wheel="dual-steel", process=True) as io:
        test = AlpineTest(io, TestRequest("dual-steel", 2500, 0.05, 0.05), tmp_path)
        test.progress = lambda status: kill(test, io.simulator)
        meta = test.run()
    assert meta["outcome"] == "aborted" and meta["abort_reason"].startswith("software error: SimulatorGone")
    run = json.loads((tmp_path / meta["id"] / "run.json").read_text())
    assert run["outcome"] == "aborted" and not (tmp_path / meta["id"] / "run.lock").exists()
    assert len(pd.read_csv(tmp_path / meta["id"] / "thermocouples.csv")) > 100

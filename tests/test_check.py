"""`rig-daq check` over the wires: against the standalone simulator every device is ✓; with each
device missing or misconfigured, that device is ✗ with the words that say what to do."""

import dataclasses
import json
import os
import struct
import subprocess
import sys
import time

import pytest
import snap7
from snap7 import SrvArea

from drivers.config import CameraConfig, LoadCellConfig
from drivers.s7.dbmap import BLOCKS, COMMANDS, MEASUREMENTS
from plc_sim.s7_server import S7Server
from rig_daq.commissioning import (
    FLOAT32_TINY,
    _plausible,
    check_camera,
    check_can,
    check_data_folder,
    check_loadcell,
    check_ni,
    check_plc,
)
from rig_daq.config import RigConfig, load_config
from tests.conftest import free_port, standalone_rig_toml


def rig_toml(path, s7, modbus, can_port, camera_dir, can_extra=""):
    return standalone_rig_toml(path, s7, modbus, can_port, camera_dir, plc="connect_timeout_s = 0.5",
                               can=can_extra, tail=f"[service]\ndata_dir = \"{path.parent / 'runs'}\"\n")


def check_can_on(config, port):
    """check_can with the CAN gateway at ``port`` on loopback."""
    can_cfg = dataclasses.replace(config.can_thermocouples, options={"host": "127.0.0.1", "port": port})
    return check_can(dataclasses.replace(config, can_thermocouples=can_cfg), seconds=1.0)


@pytest.fixture(scope="module")
def simulator(tmp_path_factory):
    """`python -m plc_sim` on its own, as a lab would point rig-daq at a rig."""
    root = tmp_path_factory.mktemp("check")
    ports = {"s7": free_port(), "modbus": free_port(), "can": free_port()}
    camera = root / "camera"
    proc = subprocess.Popen([sys.executable, "-m", "plc_sim", "--s7-port", str(ports["s7"]), "--modbus-port",
                             str(ports["modbus"]), "--export-dir", str(camera), "--camera-size", "160x120",
                             "--can-interface", "socketcand", "--can-channel", str(ports["can"]), "--speed", "1",
                             "--status-every", "100"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    while not list(camera.glob("IR_*.jpg")):
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read() if proc.poll() else ""
        time.sleep(0.2)
    yield root, ports, camera
    proc.terminate()
    proc.communicate(timeout=20)


@pytest.fixture
def config(simulator, tmp_path):
    root, ports, camera = simulator

    def make(can_extra=""):
        return load_config(rig_toml(tmp_path / "rig.toml", ports["s7"], ports["modbus"], ports["can"], camera,
                                    can_extra))
    return make


def test_all_devices_pass_against_the_standalone_simulator(simulator, tmp_path):
    root, ports, camera = simulator
    toml = rig_toml(tmp_path / "rig.toml", ports["s7"], ports["modbus"], ports["can"], camera)
    png = tmp_path / "geometry.png"
    out = subprocess.run([sys.executable, "-m", "rig_daq", "check", "--config", str(toml), "--json", "--seconds",
                          "1.5", "--annotated", str(png)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    devices = json.loads(out.stdout)["devices"]
    assert [d["name"] for d in devices] == ["PLC", "load cell", "CAN thermocouples", "wheel temperature", "camera",
                                            "data folder"]
    assert all(d["ok"] and d["address"] and d["detail"] for d in devices), devices
    by = {d["name"]: d for d in devices}
    assert by["PLC"]["values"]["blocks"] == {f"DB{b.number}": b.size for b in BLOCKS}
    assert abs(by["load cell"]["values"]["force_n"]) < 500                       # the axle is not loaded
    can = by["CAN thermocouples"]["values"]
    assert set(can["frames_per_s"]) == {"0x002", "0x003"} and min(can["frames_per_s"].values()) > 3
    assert can["shoe"]["connector"] == "TR" and 15 < can["shoe"]["temperature_c"] < 35
    wheel = by["wheel temperature"]["values"]                                    # a simulator started cold
    assert wheel["above_ambient_c"] <= wheel["start_within_c"] and wheel["hottest"] in ("beam", "shoe", "bolt")
    assert png.stat().st_size > 1000 and by["camera"]["values"]["annotated"] == str(png)
    elsewhere = tmp_path / "elsewhere"                      # the technician's shell is somewhere else
    elsewhere.mkdir()
    human = subprocess.run([sys.executable, "-m", "rig_daq", "check", "--config", str(toml), "--seconds", "1"],
                           capture_output=True, text=True, timeout=120, cwd=elsewhere)
    assert human.returncode == 0 and human.stdout.count("✓") == 6 and "✗" not in human.stdout
    beside = toml.parent / "camera-check.png"                # drawn beside rig.toml, and the line says so
    assert beside.stat().st_size > 1000 and str(beside) in human.stdout and not any(elsewhere.iterdir())


def test_a_missing_device_fails_the_check_with_exit_1(simulator, tmp_path):
    root, ports, camera = simulator
    toml = rig_toml(tmp_path / "rig.toml", free_port(), ports["modbus"], ports["can"], camera)
    out = subprocess.run([sys.executable, "-m", "rig_daq", "check", "--config", str(toml), "--seconds", "1",
                          "--annotated", str(tmp_path / "g.png")], capture_output=True, text=True, timeout=120)
    assert out.returncode == 1 and out.stdout.count("✗") == 1 and "✗ PLC" in out.stdout, out.stdout   # all of it
    assert "check the Ethernet cable" in out.stdout


def bare_server(port, blocks, put_get=True):
    if not put_get:
        return S7Server(port, put_get=False).start()
    server = snap7.Server(log=False)
    for number, size in blocks:
        server.register_area(SrvArea.DB, number, bytearray(size))
    server.start_to("127.0.0.1", port)
    return server


@pytest.mark.parametrize("blocks, put_get, words", [
    ([], False, "Permit access with PUT/GET communication from remote partner"),
    ([(10, 16), (12, 38)], True, "DB11 is not in the PLC program: import the sources `rig-daq plc export`"),
    ([(10, 16), (11, 44), (12, 20)], True, "DB12 is smaller than the map's 38 bytes"),
    ([(b.number, b.size) for b in BLOCKS], True, "the PLC is in STOP or its program does not update DB12"),
])
def test_plc_misconfigured(config, blocks, put_get, words):
    port = free_port()
    server = bare_server(port, blocks, put_get)
    try:
        cfg = config()
        finding = check_plc(dataclasses.replace(cfg, plc=dataclasses.replace(cfg.plc, port=port)), seconds=1.0)
    finally:
        server.stop()
    assert not finding.ok and words in finding.next_step + finding.detail, finding


def test_plc_heartbeat_echo_that_does_not_follow(config):
    """A PLC that scans (its counter moves) but whose program never echoes the heartbeat."""
    port = free_port()
    db10, db11, db12 = bytearray(COMMANDS.size), bytearray(44), bytearray(MEASUREMENTS.size)
    server = snap7.Server(log=False)
    for number, area in ((10, db10), (11, db11), (12, db12)):
        server.register_area(SrvArea.DB, number, area)
    server.start_to("127.0.0.1", port)
    import threading
    stop = threading.Event()

    def scan():
        n = 0
        while not stop.wait(0.05):
            n += 1
            MEASUREMENTS.field("scan_count").set(db12, n)
    thread = threading.Thread(target=scan, daemon=True)
    thread.start()
    try:
        cfg = config()
        finding = check_plc(dataclasses.replace(cfg, plc=dataclasses.replace(cfg.plc, port=port)), seconds=1.0)
    finally:
        stop.set()
        server.stop()
    assert not finding.ok and "the heartbeat echo does not follow" in finding.detail
    assert "copy DB10 heartbeat into DB12 heartbeat_echo" in finding.next_step


def test_load_cell_missing(config):
    cfg = config()
    gone = check_loadcell(dataclasses.replace(cfg, loadcell=dataclasses.replace(cfg.loadcell, port=free_port())))
    assert not gone.ok and "no connection" in gone.detail and "Modbus TCP is enabled" in gone.next_step


def test_load_cell_with_the_wrong_word_order_names_the_right_one(tmp_path, config):
    from drivers.config import LoadCellConfig
    from plc_sim.modbus_server import LoadCellServer
    port = free_port()
    server = LoadCellServer(LoadCellConfig(host="127.0.0.1", port=port)).start()
    server.set_force_n(19613.3)                         # 2000 kg, sent high word first
    try:
        cfg = config()
        finding = check_loadcell(dataclasses.replace(cfg, loadcell=dataclasses.replace(
            cfg.loadcell, port=port, word_order="little")))
    finally:
        server.close()
    assert not finding.ok and "implausible axle force" in finding.detail
    assert 'with word_order = "big" it reads 19613 N' in finding.next_step


def test_an_unloaded_cells_noise_near_zero_is_a_reading_and_swapped_words_are_not():
    """The standalone simulator's unloaded cell once sent 0.006734 N (20 N of noise around 0), and the
    check called it implausible; a round force read with its words swapped is a denormal float32."""
    g, limit = LoadCellConfig().scale, RigConfig().limits.axle_force_n.high   # as check_loadcell takes them
    assert _plausible(0.006734, g, limit) and _plausible(-0.0004, g, limit) and _plausible(0.0, g, limit)
    sent = struct.pack(">f", 2000.0)                               # 2000 kg, high word first
    swapped = struct.unpack(">f", sent[2:] + sent[:2])[0]          # read low word first
    assert 0 < abs(swapped) < FLOAT32_TINY and not _plausible(swapped * g, g, limit)
    assert not _plausible(1.5 * limit + 1.0, g, limit) and not _plausible(float("nan"), g, limit)


@pytest.mark.parametrize("extra, words", [
    ("frame_ids = { Thermocouple = 0x310, ThermocoupleHrTop = 0x311, ThermocoupleHrBottom = 0x312 }",
     "none with the module's IDs"),
    ('channels = { beam = "TL", shoe = "TR", bolt = "BL", spare = "BR" }', "spare (BR): open circuit"),
])
def test_can_misconfigured(config, extra, words):
    finding = check_can(config(extra), seconds=1.0)
    assert not finding.ok and words in finding.detail, finding


def test_can_silent_bus(config):
    from plc_sim.socketcand import SocketcandServer
    port = free_port()
    silent = SocketcandServer(port)                    # a gateway with no module behind it
    try:
        finding = check_can_on(config(), port)
    finally:
        silent.shutdown()
    assert not finding.ok and finding.detail == "no CAN frame in 1 s" and "120 Ω termination" in finding.next_step


def test_ni_daqmx_without_the_driver(config):
    finding = check_ni(config())
    assert not finding.ok
    assert "pip install 'rig-daq[ni]'" in finding.next_step or "install NI-DAQmx from ni.com" in finding.next_step


def test_camera_misconfigured(config, tmp_path, simulator):
    cfg = config()
    missing = check_camera(dataclasses.replace(cfg, camera=dataclasses.replace(cfg.camera,
                                                                              export_dir=str(tmp_path / "none"))))
    assert not missing.ok and "does not exist" in missing.detail
    empty_dir = tmp_path / "empty"
    empty_dir.mkdir()
    empty = check_camera(dataclasses.replace(cfg, camera=dataclasses.replace(cfg.camera, export_dir=str(empty_dir))))
    assert not empty.ok and "no export in the folder" in empty.detail
    big = check_camera(dataclasses.replace(cfg, camera=CameraConfig(export_dir=cfg.camera.export_dir)))
    assert not big.ok and "160×120 image" in big.detail and "rig-daq camera annotate" in big.next_step
    broken_dir = tmp_path / "broken"
    broken_dir.mkdir()
    (broken_dir / "IR_09999.jpg").write_bytes(b"\xff\xd8not a radiometric jpeg\xff\xd9")
    broken = check_camera(dataclasses.replace(cfg, camera=dataclasses.replace(cfg.camera,
                                                                             export_dir=str(broken_dir))))
    assert not broken.ok and "does not parse" in broken.detail
    old_dir = tmp_path / "old"
    old_dir.mkdir()
    newest = max(simulator[2].glob("IR_*.jpg"), key=lambda p: p.stat().st_mtime)
    stale = old_dir / newest.name
    stale.write_bytes(newest.read_bytes())
    os.utime(stale, (time.time() - 600, time.time() - 600))
    old = check_camera(dataclasses.replace(cfg, camera=dataclasses.replace(cfg.camera, export_dir=str(old_dir))))
    assert not old.ok and "600 s old" in old.detail and "not exporting now" in old.next_step


def test_data_folder_too_small(config, small_disk):
    finding = check_data_folder(config(), small_disk(4.0))
    assert not finding.ok and "an 8 h test writes about" in finding.detail and "bigger disk" in finding.next_step


def test_can_frames_of_another_layout_at_the_modules_ids(config):
    """Something else sends at 0x002 (an old module, another DBC): the cold junction it decodes to
    is impossible, and the check says the layout is not the CANmod.temp's."""
    import threading

    import can

    from plc_sim.socketcand import SocketcandServer
    port = free_port()
    other = SocketcandServer(port)
    stop = threading.Event()

    def send():
        while not stop.wait(0.05):
            other.send(can.Message(arbitration_id=0x002, data=bytes.fromhex("FFFF00000000FFFF"),
                                   is_extended_id=False))
    thread = threading.Thread(target=send, daemon=True)
    thread.start()
    try:
        finding = check_can_on(config(), port)
    finally:
        stop.set()
        other.shutdown()
    assert not finding.ok and "not the CANmod.temp's layout" in finding.detail and "dbc" in finding.next_step

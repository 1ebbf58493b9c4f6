"""Golden fixtures worked out by hand from the vendors' documents, not from our own encoders, so a
mistake made on both sides of a shared map cannot pass (PyMeasure `expected_protocol` style).

CANmod.temp (CSS Electronics documentation, "Database" and "Thermocouple high resolution top /
bottom"): Intel byte order, unsigned raw values, physical = raw × factor + offset.
S7-1200 data blocks (non-optimised): big-endian; REAL is IEEE 754 single, INT 16-bit two's
complement, UDINT 32-bit, BOOLs bit n of their byte. WP231 process value: an IEEE 754 single in
two 16-bit registers, high word first ("big" word order) unless the site says otherwise.
"""

import can
import pytest
import snap7
from pymodbus.server import ModbusTcpServer
from pymodbus.simulator import DataType, SimData, SimDevice
from snap7 import SrvArea

from drivers.config import CanThermocoupleConfig, LoadCellConfig, PlcConfig
from drivers.loadcell import LoadCell
from drivers.loadcell.wp231 import decode_force_n, encode_force_n
from drivers.s7 import PlcClient
from drivers.s7.dbmap import COMMANDS, MEASUREMENTS
from drivers.thermocouples import CanThermocouples, TcStatus
from drivers.thermocouples.canmod import HR_BOTTOM, HR_TOP, STANDARD, ModuleLayout
from plc_sim.can_module import CanModuleSender

# The manual's standard-frame example: CJ 25 °C; TL/TR/BL/BR 1/10/100/1000 °C, status 0/1/2/3.
STANDARD_EXAMPLE = "9904600A28198EBE"
# High resolution, top, by hand: CJTempHRTop 25.0 °C → (25 + 512) / 0.015625 = 34368 at bit 0;
# TLStatusHR 0 at bit 16; TLTempHR 100.5 °C → (100.5 + 16384) / 0.0078125 = 2110016 at bit 18;
# TRStatusHR 1 at bit 40; TRTempHR 300.25 °C → 2135584 at bit 42; the 64-bit sum, LSB first:
HR_TOP_FRAME = "408600C980815882"
# High resolution, bottom: CJTempHRBottom 22.5 °C → 34208; BLStatusHR 3, BLTempHR −5.25 °C → 2096480;
# BRStatusHR 2, BRTempHR 1234.0078125 °C → 2255105:
HR_BOTTOM_FRAME = "A08583F57F06A489"


def test_the_vendors_frames_decode_as_the_manual_says():
    layout = ModuleLayout()
    assert {f.name: f.frame_id for f in layout.frames.values()} == {STANDARD: 1, HR_TOP: 2, HR_BOTTOM: 3}
    assert layout.frames[STANDARD].decode(bytes.fromhex(STANDARD_EXAMPLE)) == [
        ("TL", 1.0, 0, 25.0), ("TR", 10.0, 1, 25.0), ("BL", 100.0, 2, 25.0), ("BR", 1000.0, 3, 25.0)]
    assert layout.frames[HR_TOP].decode(bytes.fromhex(HR_TOP_FRAME)) == [("TL", 100.5, 0, 25.0),
                                                                        ("TR", 300.25, 1, 25.0)]
    assert layout.frames[HR_BOTTOM].decode(bytes.fromhex(HR_BOTTOM_FRAME)) == [("BL", -5.25, 3, 22.5),
                                                                              ("BR", 1234.0078125, 2, 22.5)]


def test_our_sender_writes_the_vendors_bytes():
    layout = ModuleLayout()
    assert layout.frames[HR_TOP].encode({"TL": (100.5, 0), "TR": (300.25, 1)}, 25.0).hex().upper() == HR_TOP_FRAME
    assert layout.frames[HR_BOTTOM].encode({"BL": (-5.25, 3), "BR": (1234.0078125, 2)}, 22.5).hex().upper() == \
        HR_BOTTOM_FRAME
    assert layout.frames[STANDARD].encode({"TL": (1, 0), "TR": (10, 1), "BL": (100, 2), "BR": (1000, 3)},
                                          25.0).hex().upper() == STANDARD_EXAMPLE


def test_frame_ids_as_set_on_the_module_and_a_foreign_dbc_is_refused(tmp_path):
    config = CanThermocoupleConfig(frame_ids={"Thermocouple": 0x310, "ThermocoupleHrTop": 0x311,
                                              "ThermocoupleHrBottom": 0x312})
    channel = "fixtures-ids"
    module, daq = can.Bus(interface="virtual", channel=channel), can.Bus(interface="virtual", channel=channel)
    try:
        with CanThermocouples(config, bus=daq) as tcs:
            CanModuleSender(module, config=config).send({"TL": (88.5, "ok"), "TR": (250.0078125, "ok")}, 24.0)
            module.send(can.Message(arbitration_id=0x002, data=bytes.fromhex(HR_TOP_FRAME), is_extended_id=False))
            got = tcs.read()
        assert got["beam"].temperature_c == 88.5 and got["shoe"].temperature_c == 250.0078125
        assert got["bolt"].status is TcStatus.OPEN_CIRCUIT          # BL sent as not connected
        assert tcs.foreign_ids == {0x002}                           # the default ID is not this module's now
    finally:
        module.shutdown()
        daq.shutdown()
    with pytest.raises(ValueError, match="unknown message"):
        ModuleLayout(frame_ids={"HighRes12": 0x311})
    other = tmp_path / "other.dbc"
    other.write_text('VERSION ""\n\nNS_ :\n\nBS_:\n\nBU_: X\n\nBO_ 5 Speed: 8 X\n SG_ V : 0|16@1+ (1,0) [0|1] "" X\n')
    with pytest.raises(ValueError, match="has no message 'Thermocouple': not the CANmod.temp's layout"):
        ModuleLayout(dbc=str(other))
    with pytest.raises(ValueError, match="cannot read"):
        ModuleLayout(dbc=str(tmp_path / "missing.dbc"))


# DB12 RIG_ACT by hand: speed 20.0 km/h = 41A00000 at 0, driving power 2512.5 W = 451D0800 at 4,
# axle force 20000.0 N = 469C4000 at 16, dcv_state −1 = FFFF at 28, byte 30 = drive_running (bit 0) +
# safe_state (bit 3) = 09, byte 31 = alarm_drive_fault (bit 3) = 08, heartbeat_echo 1234 = 04D2 at 32,
# scan_count 0x12345678 at 34; everything else zero.
DB12 = bytes.fromhex("41A00000" "451D0800" "00000000" "00000000" "469C4000" "00000000" "00000000"
                     "FFFF" "09" "08" "04D2" "12345678")
DB12_VALUES = {"speed_kmh": 20.0, "driving_power_w": 2512.5, "axle_force_n": 20000.0, "dcv_state": -1,
               "drive_running": True, "safe_state": True, "alarm_drive_fault": True, "heartbeat_echo": 1234,
               "scan_count": 0x12345678}
# DB10 RIG_CMD by hand: speed setpoint 20.0 at 0, power setpoint 4014.5 W = 457AE800 at 4, force setpoint
# 20000.0 at 8, byte 12 = drive_on + load_on + brake_loop_on (bits 0–2) = 07, heartbeat 7 = 0007 at 14.
DB10 = bytes.fromhex("41A00000" "457AE800" "469C4000" "07" "00" "0007")


def test_data_block_bytes_as_the_s7_lays_them_out(port):
    assert len(DB12) == MEASUREMENTS.size and len(DB10) == COMMANDS.size
    assert bytes(MEASUREMENTS.encode(DB12_VALUES)) == DB12
    decoded = MEASUREMENTS.decode(DB12)
    assert {k: decoded[k] for k in DB12_VALUES} == DB12_VALUES and decoded["load_active"] is False
    server = snap7.Server(log=False)                              # a bare snap7 server holding the bytes
    db10, db12 = bytearray(COMMANDS.size), bytearray(DB12)
    server.register_area(SrvArea.DB, COMMANDS.number, db10)
    server.register_area(SrvArea.DB, MEASUREMENTS.number, db12)
    server.start_to("127.0.0.1", port)
    try:
        with PlcClient(PlcConfig(host="127.0.0.1", port=port)) as plc:
            got = plc.read_measurements()
            assert {k: got[k] for k in DB12_VALUES} == DB12_VALUES
            plc.write_setpoints(speed_kmh=20.0, driving_power_w=4014.5, axle_force_n=20000.0)
            plc.write_commands(drive_on=True, load_on=True, brake_loop_on=True)
            for _ in range(7):
                plc.beat()
        assert bytes(db10) == DB10
    finally:
        server.stop()


# WP231 process value 2000.0 kg = IEEE 754 44FA0000: registers 0x44FA, 0x0000 (high word first);
# 1500.25 kg = 44BB8800. At the rig's 9.80665 N/kg: 19613.3 N and 14712.46... N.
@pytest.mark.parametrize("registers, word_order, kg", [([0x44FA, 0x0000], "big", 2000.0),
                                                       ([0x0000, 0x44FA], "little", 2000.0),
                                                       ([0x44BB, 0x8800], "big", 1500.25)])
def test_wp231_registers_for_a_known_weight(registers, word_order, kg):
    config = LoadCellConfig(word_order=word_order)
    assert decode_force_n(config, registers) == pytest.approx(kg * 9.80665, rel=1e-12)
    assert encode_force_n(config, kg * 9.80665) == registers


def test_wp231_over_modbus_from_hand_made_registers(port):
    import asyncio
    import threading

    device = SimDevice(id=1, simdata=[SimData(100, count=2, values=[0x44FA, 0x0000], datatype=DataType.REGISTERS)])
    loop = asyncio.new_event_loop()
    threading.Thread(target=loop.run_forever, daemon=True).start()

    async def start():
        server = ModbusTcpServer(device, address=("127.0.0.1", port))
        await server.serve_forever(background=True)
        return server
    server = asyncio.run_coroutine_threadsafe(start(), loop).result(5)
    try:
        with LoadCell(LoadCellConfig(host="127.0.0.1", port=port, register=100)) as cell:
            sample = cell.read()
        assert sample.ok and sample.force_n == pytest.approx(19613.3, abs=1e-3)
    finally:
        asyncio.run_coroutine_threadsafe(server.shutdown(), loop).result(5)
        loop.call_soon_threadsafe(loop.stop)

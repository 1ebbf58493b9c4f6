"""The readers against files written by hand from their specifications, or by the format's own library.

Expected times are worked out by hand: 2018-03-12 10:15:30.5 in Johannesburg (UTC+2, no daylight
saving) is 08:15:30.5 UTC = 1520842530.5 s since 1970; LabVIEW's epoch (1904-01-01 UTC) is
66·365 + 17 leap days = 24107 days = 2082844800 s earlier, so the same instant is X = 3603687330.5.
"""

from __future__ import annotations

from datetime import datetime
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from drivers.camera.flir_tools import read_tools_csv
from drivers.config import ConfigError
from rig_daq.legacy.camera import camera_files, exif_time
from rig_daq.legacy.mapping import load_map, parse_map
from rig_daq.legacy.plc_log import read_plc_log
from rig_daq.legacy.sources import LegacyFileError
from rig_daq.legacy.thermocouples import read_lvm, read_tdms

FIXTURES = Path(__file__).parent / "fixtures"
T0 = 1520842530.5
JOBURG = parse_map({"clock": {"timezone": "Africa/Johannesburg"}})


def test_lvm_two_segments_decimal_comma_relative_time() -> None:
    source = read_lvm(FIXTURES / "two_segments_decimal_comma.lvm", JOBURG)
    # segment 1 at 10:15:30,5 local, segment 2 at 10:15:40,5; X from 0 in steps of 0,1
    np.testing.assert_allclose(source.clock_s - T0, [0.0, 0.1, 0.2, 10.0, 10.1], atol=1e-6)
    np.testing.assert_allclose(source.values["shoe"], [31.25, 31.5, 31.75, 33.0, 33.25])
    np.testing.assert_allclose(source.values["beam"], [24.5, 24.51, 24.52, 24.6, 24.61])
    np.testing.assert_allclose(source.values["bolt"], [23.0, 23.01, 23.02, 23.1, 23.11])


def test_lvm_absolute_time_is_utc_since_1904_whatever_the_zone() -> None:
    for legacy in (JOBURG, parse_map({})):
        source = read_lvm(FIXTURES / "absolute_comma.lvm", legacy)
        np.testing.assert_allclose(source.clock_s - T0, [0.0, 0.1, 0.2], atol=1e-6)
        np.testing.assert_allclose(source.values["shoe"], [31.25, 31.5, 31.75])


def test_tdms_waveform_written_by_nptdms(tmp_path: Path) -> None:
    from nptdms import ChannelObject, TdmsWriter

    path = tmp_path / "log.tdms"
    start = np.datetime64("2018-03-12T08:15:30.500", "us")   # TDMS times are UTC
    with TdmsWriter(path) as writer:
        for block in (np.arange(0, 5), np.arange(5, 8)):    # two segments, as LabVIEW appends them
            writer.write_segment([ChannelObject("Temperatures", f"Temperature_{i}", 20.0 + i + block * 0.5,
                                                properties={"wf_start_time": start, "wf_increment": 0.1})
                                  for i in range(3)])
    source = read_tdms(path, JOBURG)
    np.testing.assert_allclose(source.clock_s - T0, np.arange(8) * 0.1, atol=1e-6)
    np.testing.assert_allclose(source.values["shoe"], 21.0 + np.arange(8) * 0.5)


def test_flir_tools_csv_header_and_frames() -> None:
    export = read_tools_csv(FIXTURES / "flir_tools_two_frames.csv")
    assert export.header["File"] == r"C:\FLIR\Rig tests\IR_00042.jpg"
    assert export.parameters == {"emissivity": 0.95, "reflected_c": 20.0, "distance_m": 1.0, "humidity_pct": 50.0,
                                 "atmosphere_c": 20.0, "optics_c": 20.0, "optics_transmission": 1.0}
    assert [n for n, _ in export.frames] == [1, 2]
    np.testing.assert_allclose(export.frames[0][1][2], [32.1, 32.2, 32.3, 32.4])
    np.testing.assert_allclose(export.frames[1][1][:, 0], [40.1, 41.1, 42.1])


def test_bare_matrix_is_one_frame(tmp_path: Path) -> None:
    path = tmp_path / "IR_1.csv"
    path.write_text("30.5;31,25\n32;33,75\n")
    export = read_tools_csv(path)
    np.testing.assert_allclose(export.frames[0][1], [[30.5, 31.25], [32.0, 33.75]])


def test_exif_original_time_written_by_pillow(tmp_path: Path) -> None:
    exif = Image.Exif()
    ifd = exif.get_ifd(0x8769)
    ifd[0x9003] = "2018:03:12 10:15:30"   # DateTimeOriginal, the camera's local time
    ifd[0x9291] = "500"                   # SubSecTimeOriginal
    path = tmp_path / "IR_00001.jpg"
    Image.new("L", (8, 8)).save(path, exif=exif)
    assert exif_time(path, JOBURG) == pytest.approx(T0, abs=1e-6)


def test_plc_gui_semicolon_decimal_comma_through_the_map(tmp_path: Path) -> None:
    legacy = parse_map({"plc": {"time_column": "Zeit", "time_format": "%Y-%m-%d %H:%M:%S", "decimal": ",",
                                "columns": {"speed_kmh": "v", "driving_power_w": "P", "axle_force_n": "",
                                            "motor_torque_nm": "", "braking_pressure_bar": ""}},
                        "clock": {"timezone": "Africa/Johannesburg"}})
    rows = [f"2018-03-12 10:15:{30 + i:02d};20,{i};1390,5" for i in range(20)] + \
           [f"2018-03-12 10:{16 + i // 60:02d}:{i % 60:02d};20,0;3890,25" for i in range(60)]
    path = tmp_path / "plc.csv"
    path.write_text("Zeit;v;P\n" + "\n".join(rows) + "\n")
    source = read_plc_log(path, legacy)
    assert source.clock_s[0] == T0 - 0.5
    assert source.values["speed_kmh"][3] == pytest.approx(20.3)
    assert source.values["driving_power_w"][-1] == pytest.approx(3890.25)


def test_one_column_named_keeps_the_other_defaults() -> None:
    """Every key of legacy.toml is optional, in [plc.columns] too: a table merges over the defaults."""
    columns = parse_map({"plc": {"columns": {"speed_kmh": "Geschwindigkeit"}}}).plc.columns
    assert columns == {**load_map(None).plc.columns, "speed_kmh": "Geschwindigkeit"}
    assert "motor_torque_nm" not in parse_map({"plc": {"columns": {"motor_torque_nm": ""}}}).plc.columns
    channels = parse_map({"thermocouples": {"channels": {"bolt": "AI3"}}}).thermocouples.channels
    assert channels == {"beam": "Temperature_0", "shoe": "Temperature_1", "bolt": "AI3"}


def test_map_defaults_and_bad_keys(tmp_path: Path) -> None:
    assert load_map(None).plc.columns["driving_power_w"] == "Power"
    example = Path(__file__).parents[2] / "deploy" / "legacy.example.toml"
    assert load_map(example).thermocouples.channels["shoe"] == "Temperature_1"
    for text, message in (("[plc]\ncolumns = { driving_power_w = '' }\n", "driving_power_w"),
                          ("[clock]\ntimezone = 'Mars/Olympus'\n", "not a known time zone"),
                          ("[plc]\ncolumns = { speed_kmh = 'S', driving_power_w = 'P', rpm = 'R' }\n", "rpm"),
                          ("[plcs]\n", "unknown section")):
        path = tmp_path / "legacy.toml"
        path.write_text(text)
        with pytest.raises(ConfigError, match=message):
            load_map(path)


def test_lvm_datetime_is_read_in_the_map_zone() -> None:
    utc = read_lvm(FIXTURES / "two_segments_decimal_comma.lvm", parse_map({}))
    joburg = read_lvm(FIXTURES / "two_segments_decimal_comma.lvm", JOBURG)
    assert utc.clock_s[0] - joburg.clock_s[0] == pytest.approx(2 * 3600)
    assert datetime.fromtimestamp(utc.clock_s[0]).microsecond == 500000


def test_camera_files_in_order_once_each(tmp_path: Path) -> None:
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        for name in ("IR_00002.jpg", "IR_00001.jpg"):
            (tmp_path / folder / name).write_bytes(b"")
    assert [p.name for p in camera_files([tmp_path / "a"])] == ["IR_00001.jpg", "IR_00002.jpg"]
    with pytest.raises(LegacyFileError, match="same name as"):
        camera_files([tmp_path / "a", tmp_path / "b"])
    (tmp_path / "a" / "IR_00003.csv").write_text("1,2\n")
    with pytest.raises(LegacyFileError, match="mixes radiometric JPEGs and CSV exports"):
        camera_files([tmp_path / "a"])
    with pytest.raises(LegacyFileError, match="does not exist"):
        camera_files([tmp_path / "c"])

"""The rig configuration file: defaults, the shipped example, and clear errors."""

from pathlib import Path

import pytest

from drivers.config import ConfigError
from rig_daq.config import RigConfig, load_config, parse_config

EXAMPLE = Path(__file__).resolve().parents[2] / "deploy" / "rig.example.toml"


def test_example_config_loads_and_changes_what_it_says():
    cfg = load_config(EXAMPLE)
    assert cfg.plc.host == "192.168.0.10" and cfg.plc.slot == 1
    assert cfg.limits.speed_kmh.high == 25.0 and cfg.limits.speed_kmh.unit == "km/h"
    assert cfg.loadcell.register == 100 and cfg.loadcell.scale == pytest.approx(9.80665)
    assert cfg.can_thermocouples.channels == {"beam": "TL", "shoe": "TR", "bolt": "BL"}
    assert cfg.can_thermocouples.frame_ids == {"Thermocouple": 0x001, "ThermocoupleHrTop": 0x002,
                                               "ThermocoupleHrBottom": 0x003}
    assert cfg.camera.line_l1 == ((320, 300), (320, 460)) and cfg.camera.emissivity is None


def test_empty_config_is_the_defaults():
    assert parse_config({}) == RigConfig()
    assert parse_config({"camera": {"emissivity": 0.9}}).camera.emissivity == 0.9


@pytest.mark.parametrize("raw, fragment", [
    ({"plcc": {}}, "unknown section(s) plcc"),
    ({"plc": {"hots": "x"}}, "unknown key(s) hots in [plc]"),
    ({"plc": {"port": "102"}}, "[plc].port must be a number"),
    ({"limits": {"speed_kmh": [30, 10]}}, "[limits].speed_kmh must be [low, high] in km/h"),
    ({"camera": {"region_a1": [1, 2, 3]}}, "[camera].region_a1 must look like"),
    ({"camera": {"line_l1": [[1, 2], [3, -4]]}}, "non-negative pixel integers"),
    ({"loadcell": {"word_order": 1}}, "[loadcell].word_order must be a str"),
    ({"camera": {"emissivity": "high"}}, "[camera].emissivity must be a number"),
])
def test_bad_keys_are_named(raw, fragment):
    with pytest.raises(ConfigError) as info:
        parse_config(raw)
    assert fragment in str(info.value)


def test_file_errors_name_the_file(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "rig.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[plc\nhost = 1")
    with pytest.raises(ConfigError, match="bad.toml is not valid TOML"):
        load_config(bad)
    wrong = tmp_path / "wrong.toml"
    wrong.write_text("[plc]\nslot = 'one'\n")
    with pytest.raises(ConfigError, match=r"wrong.toml: \[plc\].slot must be a number"):
        load_config(wrong)

"""rig.toml owned by the application and bounded (rig_daq/config.py): each bad value refused with
exit 2 naming [section].key before anything connects, the shipped examples accepted, and a raised
limit taken only with its reason, which every run then logs."""

import dataclasses
import json
import pathlib

import pandas as pd
import pytest

from drivers.config import ConfigError
from rig_daq.config import (
    PROTOCOL_BRAKE_LIMIT_C,
    RIG_MAX_BRAKING_POWER_W,
    ProtocolConfig,
    RigConfig,
    load_config,
    parse_config,
)

ROOT = pathlib.Path(__file__).resolve().parents[1]

# (rig.toml text, the key the refusal names, words of what is allowed)
BAD = [
    ("[protocol]\nbrake_limit_c = 350\n", "[protocol].brake_limit_c = 350 °C is above the protocol's 300 °C",
     "limits_override_reason"),
    ("[protocol]\nbrake_limit_c = -5\n", "[protocol].brake_limit_c = -5 °C", "must be (0, 400] °C"),
    ("[protocol]\nmax_braking_power_w = 1e9\n", "[protocol].max_braking_power_w = 1e+09 W", "must be (0, 4000] W"),
    ('[protocol]\nthermocouple_source = "usb"\n', "[protocol].thermocouple_source = 'usb'", "one of can, ni"),
    ("[camera]\ninterval_s = 0\n", "[camera].interval_s = 0 s", "must be (0, 3600] s"),
    ("[protocol]\ntyre_limit_c = 90\nlimits_override_reason = \"tyre study\"\nbrake_limit_c = 500\n",
     "[protocol].brake_limit_c = 500 °C", "(0, 400] °C"),
    ("[protocol]\nplc_frozen_s = 0\n", "[protocol].plc_frozen_s = 0 s", "must be (0, 60] s"),
    ("[protocol]\nload_fault_pct = 1\n", "[protocol].load_fault_pct = 1 %", "above load_tolerance_pct"),
    ("[plc]\nport = 70000\n", "[plc].port = 70000", "[1, 65535]"),
    ("[plc]\nslot = 1.5\n", "[plc].slot must be a whole number", "1.5"),
    ('[loadcell]\nword_order = "middle"\n', "[loadcell].word_order = 'middle'", "one of big, little"),
    ("[ni_thermocouples]\nrate_hz = 10.0\n", "unknown key(s) rate_hz in [ni_thermocouples]", "valid:"),
    ("[protocol]\nsettle_s = inf\n", "[protocol].settle_s must be a number", "inf"),
    ("[protocol]\nstart_within_c = 0.5\n", "[protocol].start_within_c = 0.5 °C", "must be [2, 50] °C"),
]




@pytest.mark.parametrize("text, key, allowed", BAD, ids=[b[1].split(" ")[0] for b in BAD])
def test_a_bad_value_is_refused_naming_its_key(text, key, allowed):
    with pytest.raises(ConfigError) as info:
        parse_config(__import__("tomllib").loads(text))
    assert key in str(info.value) and allowed in str(info.value)


# five bad values through `check`; one of them through `run` and `serve` as well
CLI = [("check", b) for b in BAD[:5]] + [("run", BAD[0]), ("serve", BAD[4])]


@pytest.mark.parametrize("command, bad", CLI, ids=[f"{c}-{b[1].split(' ')[0]}" for c, b in CLI])
def test_each_command_refuses_it_with_exit_2_before_connecting(tmp_path, cli, command, bad):
    text, key, allowed = bad
    config = tmp_path / "rig.toml"
    config.write_text("[plc]\nhost = \"127.0.0.1\"\nport = 1\n" + text)   # nothing listens there: a connect would fail
    args = {"check": ["check", "--config", str(config)],
            "run": ["run", "--config", str(config), "--wheel", "dual-steel", "--power", "2500", "--out",
                    str(tmp_path / "runs")],
            "serve": ["serve", "--config", str(config), "--data-dir", str(tmp_path / "runs")]}[command]
    out = cli(*args)
    assert out.returncode == 2, (out.stdout, out.stderr)
    assert key in out.stderr and str(config) in out.stderr
    assert "Traceback" not in out.stderr and "PLC" not in out.stderr
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


@pytest.mark.parametrize("example", ["deploy/rig.example.toml", "deploy/linux/rig.toml"])
def test_the_shipped_examples_are_accepted(example):
    config = load_config(ROOT / example)
    assert config.protocol.brake_limit_c <= PROTOCOL_BRAKE_LIMIT_C
    assert config.protocol.max_braking_power_w <= RIG_MAX_BRAKING_POWER_W


def test_every_numeric_protocol_setting_has_a_range():
    for f in dataclasses.fields(ProtocolConfig):
        if f.type in ("float", "int"):
            assert "allowed" in f.metadata, f"[protocol].{f.name} has no range"


def test_a_limit_raised_in_rig_toml_with_its_reason_is_logged_in_the_run(tmp_path):
    from rig_daq.protocol import AlpineTest, TestRequest
    from rig_daq.rig.simulated import simulated_rig

    config = parse_config({"protocol": {"brake_limit_c": 320.0,
                                        "limits_override_reason": "fade study, approved by the lab manager"}})
    assert config.protocol.raised_limits
    with simulated_rig(config, wheel="dual-steel") as io:
        meta = AlpineTest(io, TestRequest("dual-steel", 1000, 10 / 3600, 10 / 3600), tmp_path).run()
    assert meta["outcome"] == "completed", meta["abort_reason"]
    assert meta["limits"] == {"brake_c": 320.0, "tyre_c": 80.0, "raised": True,
                              "override": "fade study, approved by the lab manager"}
    events = pd.read_csv(tmp_path / meta["id"] / "events.csv")
    logged = events[events["message"].str.startswith("limits raised")]["message"].tolist()
    assert logged == ["limits raised above the protocol's: brake 320 °C, tyre 80 °C; reason: fade study, approved "
                      "by the lab manager"]
    again = json.loads((tmp_path / meta["id"] / "run.json").read_text())
    assert again["limits"]["override"] == meta["limits"]["override"]


def test_a_lowered_limit_needs_no_reason_and_is_not_raised():
    config = parse_config({"protocol": {"brake_limit_c": 250.0, "tyre_limit_c": 70.0}})
    assert config.protocol.brake_limit_c == 250.0 and not config.protocol.raised_limits
    assert parse_config({}) == RigConfig()


def test_the_example_documents_every_key_of_every_section():
    """deploy/rig.example.toml is where a lab reads what it may set: every key there, set or commented."""
    import re

    text = (ROOT / "deploy" / "rig.example.toml").read_text()
    for section in dataclasses.fields(RigConfig):
        body = re.search(rf"^\[{section.name}\]\n(.*?)(?=^\[|\Z)", text, re.S | re.M)
        assert body, f"[{section.name}] is missing from the example"
        for key in dataclasses.fields(section.type if isinstance(section.type, type) else type(
                getattr(RigConfig(), section.name))):
            assert re.search(rf"^#? ?{key.name} =", body.group(1), re.M), f"[{section.name}].{key.name} undocumented"


@pytest.mark.parametrize("text, words", [
    ("[limits]\ndriving_power_w = [0, 1e9]\n", "driving_power_w = [0, 1e+09] W: must lie within the rig's rated"),
    ("[limits]\nspeed_kmh = [0, 1e6]\n", "[limits].speed_kmh = [0, 1e+06] km/h: must lie within"),
    ("[limits]\naxle_force_n = [0, 1e9]\n", "[limits].axle_force_n = [0, 1e+09] N: must lie within"),
    ("[can_thermocouples]\nchannels = {beam = 5, shoe = \"ZZ\"}\n", "[can_thermocouples].channels.beam = 5: must be"),
    ("[can_thermocouples]\nchannels = {shoe = \"ZZ\"}\n", "channels.shoe = 'ZZ': must be one of TL"),
    ("[can_thermocouples]\nchannels = {beam = \"TL\", shoe = \"TL\"}\n", "two thermocouples on one channel"),
    ("[can_thermocouples]\nframe_ids = {CANmodTemp = 0x20000000}\n", "must be a CAN identifier"),
    ("[ni_thermocouples]\nchannels = {beam = 3}\n", "[ni_thermocouples].channels.beam = 3: must be a channel name"),
    ("[service]\ntoken = \"x\"\n", "[service].token is 1 characters: a service token must be at least 16"),
    ("[calibration.shoe]\nreference = \"CAL-1\"\ndue = \"2026-02-30\"\n", "[calibration.shoe].due = '2026-02-30'"),
    ("[calibration.camera]\ndue = \"2027-01-01\"\n", "[calibration.camera] needs both reference and due"),
    ("[rig]\nlab = \"Lab 4\\nand more\"\n", "[rig].lab must be one line"),
    ("[calibration]\nwarn_days = -1\n", "[calibration].warn_days = -1 days: must be [0, 365] days"),
    ("[calibration.wheel]\nreference = \"x\"\n", "unknown key(s) wheel in [calibration]"),
    ("[service]\ntrusted_proxies = \"10.0.0.1, not-an-address\"\n", "'not-an-address' is not an IP address"),
    ("[plc]\nread_timeout_s = 5\n", "[plc].read_timeout_s = 5 s: must be"),
    ("[store]\nquery_memory_mb = 100000\n", "[store].query_memory_mb = 100000 MB: must be"),
    ("[store]\nquery_memory_mb = 256\nquery_answer_mb = 64\n", "must be at least 16 × query_answer_mb"),
])
def test_hostile_settings_are_refused_by_key(tmp_path, text, words):
    """Settings a probe got accepted: past the rig's rated values, channels that do not exist, a CAN id
    past 29 bits, a one-character token, a PLC time-out beyond the watchdog, a query bound off the scale."""
    path = tmp_path / "rig.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as refused:
        load_config(path)
    assert words in str(refused.value), str(refused.value)


def test_narrowed_limits_and_known_channels_are_accepted(tmp_path):
    path = tmp_path / "rig.toml"
    path.write_text("[limits]\ndriving_power_w = [0, 12000]\n[can_thermocouples]\nchannels = {beam = \"BR\", "
                    "shoe = \"TR\", bolt = \"BL\"}\nframe_ids = {CANmodTemp = 0x1FFFFFFF}\n"
                    "[service]\ntrusted_proxies = \"10.0.0.0/8\"\n")
    config = load_config(path)
    assert config.limits.driving_power_w.high == 12000 and config.service.proxies == ["10.0.0.0/8"]

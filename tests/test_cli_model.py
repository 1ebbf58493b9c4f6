"""`rig-daq model …` as a user runs it: a real process, its output and its files (the usage errors in
this process, through the same main)."""

import json

import pandas as pd
import pytest

from rig_daq.thermal import wheel_model
from tests.conftest import rig_daq


def test_params_json_has_the_documented_keys():
    out = rig_daq("model", "params", "--wheel", "dual-cfrp", "--json")
    assert out.returncode == 0, out.stderr
    params = json.loads(out.stdout)
    assert list(params) == ["U_ba", "U_sb", "U_sa", "U_sr", "U_rt", "U_ra", "U_ta",
                            "C_b", "C_s", "C_r", "C_t", "Q_friction", "Q_hysteresis"]
    assert params == pytest.approx(wheel_model("dual-cfrp").parameters.as_dict())


def test_params_table_is_readable():
    out = rig_daq("model", "params", "--wheel", "single-steel")
    assert out.returncode == 0
    assert "U_sr" in out.stdout and "W/°C" in out.stdout and "17.45" in out.stdout


def test_steady_json_balances_and_warns_above_limits():
    out = rig_daq("model", "steady", "--wheel", "dual-cfrp", "--power", "4000", "--ambient", "20", "--json")
    assert out.returncode == 0
    result = json.loads(out.stdout)
    assert set(result["temperature_c"]) == {"beam", "shoe", "rim", "tyre"}
    assert set(result["heat_flow_w"]) == {"shoe_beam", "shoe_rim", "rim_tyre", "beam_air", "shoe_air",
                                          "rim_air", "tyre_air"}
    to_air = sum(v for k, v in result["heat_flow_w"].items() if k.endswith("_air"))
    assert to_air == pytest.approx(4000 + 19.59 + 697.1)
    assert "above the 300 °C abort limit" in out.stderr
    assert "120 °C service limit" in out.stderr


def test_simulate_writes_csv_and_plot(tmp_path):
    csv, png = tmp_path / "run" / "sim.csv", tmp_path / "sim.png"
    out = rig_daq("model", "simulate", "--wheel", "single-aluminium", "--power", "4000", "--hours", "4",
                  "--csv", str(csv), "--plot", str(png), "--json")
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    df = pd.read_csv(csv, index_col="t_s")
    assert len(df) == 481 and list(df.columns) == ["braking_power_w", "beam_c", "shoe_c", "rim_c", "tyre_c"]
    assert summary["final_c"]["tyre"] == pytest.approx(df["tyre_c"].iloc[-1], abs=1e-5)
    # The tyre passes its limit during the 4 h at 4 kW on this wheel; the time is the first sample over.
    reached = summary["limit_reached_s"]["tyre"]
    assert df["tyre_c"].loc[reached] >= 80 and df["tyre_c"].loc[reached - 30] < 80
    assert summary["limit_reached_s"]["shoe"] is None
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


def test_simulate_table_and_initial_state(tmp_path):
    out = rig_daq("model", "simulate", "--wheel", "dual-steel", "--power", "2500", "--hours", "2",
                  "--initial", "25,25,25,25", "--step", "60", "--csv", str(tmp_path / "a.csv"))
    assert out.returncode == 0, out.stderr
    assert "t (h)" in out.stdout and "shoe °C" in out.stdout
    df = pd.read_csv(tmp_path / "a.csv", index_col="t_s")
    assert df.iloc[0][["beam_c", "shoe_c", "rim_c", "tyre_c"]].tolist() == [25.0] * 4
    assert df.index[-1] == 7200


def test_max_tyre_json_and_curve():
    out = rig_daq("model", "max-tyre", "--wheel", "dual-steel", "--power", "2500", "--initial", "40",
                  "--hours", "4", "--curve", "--json")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result["curve"][0] == {"t_s": 0.0, "max_tyre_c": 40.0}
    assert result["max_tyre_c"] == result["curve"][-1]["max_tyre_c"]
    assert 40 < result["max_tyre_c"] < result["steady_max_tyre_c"] == pytest.approx(40 + 2500 / 78.49)


def test_limit_json():
    out = rig_daq("model", "limit", "--wheel", "dual-cfrp", "--power", "4000", "--json")
    assert out.returncode == 0
    times = json.loads(out.stdout)["time_to_limit_s"]
    assert times["tyre"] is None and times["shoe"] > 0


@pytest.mark.parametrize("args, fragment", [
    (["model", "params", "--wheel", "dual-titanium"], "choose from 'dual-steel'"),
    (["model", "steady", "--wheel", "dual-steel", "--power", "-5"], "braking power must be >= 0 W"),
    (["model", "steady", "--wheel", "dual-steel", "--power", "lots"], "not a number"),
    (["model", "simulate", "--wheel", "dual-steel", "--power", "1", "--hours", "1", "--csv", "x.csv",
      "--initial", "25,25"], "expected 4 temperatures (beam,shoe,rim,tyre)"),
    (["model", "simulate", "--wheel", "dual-steel", "--power", "1", "--hours", "1", "--csv", "x.csv",
      "--initial", "25,hot,25,25"], "comma-separated temperatures"),
    (["model", "simulate", "--wheel", "dual-steel", "--power", "1", "--hours", "1", "--csv", "x.csv",
      "--step", "-30"], "must be > 0"),
    (["model", "simulate", "--wheel", "dual-steel", "--power", "1", "--hours", "0", "--csv", "x.csv"],
     "must be > 0"),
    (["model", "max-tyre", "--wheel", "single-cfrp", "--power", "1", "--hours", "1", "--initial", "30"],
     "tested wheels"),
])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(args, fragment, tmp_path, cli, monkeypatch):
    monkeypatch.chdir(tmp_path)   # the relative --csv x.csv
    out = cli(*args)
    assert out.returncode == 2
    assert fragment in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_camera_stats_and_annotate(tmp_path):
    import numpy as np

    from plc_sim.flir_export import write_flir_jpeg
    img = np.full((480, 640), 30.0)
    img[300:324, 280:360] = 85.0
    img[262:286, 280:360] = 70.0
    image = write_flir_jpeg(tmp_path / "IR_0001.jpg", img)
    out = rig_daq("camera", "stats", str(image), "--json")
    assert out.returncode == 0, out.stderr
    stats = json.loads(out.stdout)[0]
    assert stats["tyre_max_c"] == pytest.approx(85.0, abs=0.05) and stats["rim_c"] == pytest.approx(70.0, abs=0.05)
    png = tmp_path / "check.png"
    assert rig_daq("camera", "annotate", str(image), "--out", str(png)).returncode == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    bad = tmp_path / "bad.jpg"
    bad.write_bytes(b"nope")
    out = rig_daq("camera", "stats", str(bad))
    assert out.returncode == 2 and "bad.jpg: not a JPEG" in out.stderr

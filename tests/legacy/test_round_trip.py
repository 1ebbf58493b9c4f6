"""A simulated test written in the old rig's formats with its PCs' clocks off, imported back.

The camera's clock is 7 s fast and the thermocouple PC's 3 s slow; the PLC PC logged on its own
whole seconds (rig_testdata.legacy_export). The import must find those offsets within 1 s, give the
same values at the same instants, the phases within seconds, and the same fit.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rig_daq.live_history import from_run_folder
from rig_testdata.legacy_export import epoch_s, export_run
from tests.conftest import run_main

from .conftest import BRAKING_ROWS, import_args

OFFSETS = {"thermocouples": -3.0, "camera": 7.0}


def _import(run: Path, wheel: str, sim_map: Path, tmp: Path, **formats: object) -> tuple[dict, Path, dict]:
    files = export_run(run, tmp / "legacy", OFFSETS, **formats)
    done = run_main(*import_args(files, wheel, sim_map, tmp / "imported", "--json"))
    assert done.returncode == 0, done.stderr
    meta = json.loads(done.stdout)
    return files, tmp / "imported" / meta["id"], meta


@pytest.mark.parametrize("formats", [
    {"thermocouples": "lvm", "camera": "jpeg"},
    {"thermocouples": "tdms", "camera": "jpeg"},
    {"thermocouples": "lvm", "camera": "tools-csv", "separator": "Comma", "time_pref": "Absolute",
     "segment_s": 900.0},
    {"thermocouples": "lvm", "camera": "matrix", "decimal": ",", "timezone": "Africa/Johannesburg"},
], ids=["lvm+jpeg", "tdms+jpeg", "lvm-comma-absolute-4-segments+flir-tools-csv", "lvm-decimal-comma+bare-matrix"])
def test_round_trip(sim_runs: dict, sim_map: Path, tmp_path: Path, formats: dict) -> None:
    run = sim_runs["dual-steel"]
    # with a time zone the old PCs showed Johannesburg time, and the map says so
    files, folder, meta = _import(run, "dual-steel", _with_zone(sim_map, tmp_path, formats.get("timezone")),
                                  tmp_path, **formats)
    shift = files["plc_shift_s"]
    offsets = meta["imported"]["offsets"]
    assert meta["source"] == "imported" and meta["outcome"] == "imported"
    assert {o["kind"] for o in meta["imported"]["originals"]} == {"plc", "thermocouples", "camera"}
    assert all(len(o["sha256"]) == 64 for o in meta["imported"]["originals"])

    # offsets found within 1 s of the truth (source clock − PLC PC clock)
    assert offsets["thermocouples"]["used_s"] == pytest.approx(files["true_offsets"]["thermocouples"], abs=1.0)
    original = {name: pd.read_csv(run / f"{name}.csv") for name in ("plc", "thermocouples", "thermal", "events")}
    imported = {name: pd.read_csv(folder / f"{name}.csv") for name in ("plc", "thermocouples", "thermal", "events")}
    if formats["camera"] == "jpeg":
        assert offsets["camera"]["used_s"] == pytest.approx(files["true_offsets"]["camera"], abs=1.0)
    else:   # no clock: the sequence is placed on the camera's 30 s grid
        assert offsets["camera"]["first_image_after_plc_start_s"] == pytest.approx(
            files["first_capture_after_plc_start_s"], abs=1.0)

    # the same samples, at the same instants (on the PLC PC's clock: the original's + shift)
    for name, columns in (("plc", ["speed_kmh", "driving_power_w", "axle_force_n", "motor_torque_nm",
                                   "braking_pressure_bar"]),
                          ("thermocouples", ["beam_c", "shoe_c", "bolt_c"]),
                          ("thermal", ["tyre_avg_c", "tyre_max_c", "rim_c"])):
        a, b = original[name], imported[name]
        assert len(a) == len(b), name
        tolerance = 2e-3 if name == "thermal" and formats["camera"] != "jpeg" else 1e-4   # CSV exports: 3 decimals
        np.testing.assert_allclose(b[columns].to_numpy(), a[columns].to_numpy(), atol=tolerance, err_msg=name)
        moved = epoch_s(b["utc"]) - (epoch_s(a["utc"]) + shift)
        if name == "thermal":
            # the original logged each image when it noticed it (the first at 1 s, others a poll or
            # two late); the import has when the camera took it
            assert np.median(np.abs(moved)) < 1.0 and -4.0 < moved.min() and moved.max() < 1.0, name
        else:
            assert np.abs(moved).max() < 1.0, name
    # the braking power as `rig-daq run` computed it
    # (row by row: the phase edges found from the data may fall a row either side of the original's)
    found, logged = imported["plc"]["braking_power_w"], original["plc"]["braking_power_w"]
    both = found.notna() & logged.notna()
    assert abs(int(found.notna().sum()) - int(logged.notna().sum())) <= 2 and both.sum() > BRAKING_ROWS
    np.testing.assert_allclose(found[both], logged[both], atol=3.0)

    # the phases within a few seconds
    def phase_times(events: pd.DataFrame, extra: float = 0.0) -> dict[str, float]:
        phases = events[events["kind"] == "phase"]
        return dict(zip(phases["message"], epoch_s(phases["utc"]) + extra, strict=True))

    found, truth = phase_times(imported["events"]), phase_times(original["events"], shift)
    for phase in ("loading", "spin-up", "free-roll", "braking", "stopping", "done"):
        assert found[phase] == pytest.approx(truth[phase], abs=3.0), phase
    assert (folder / "camera" / Path(imported["thermal"]["file"].iloc[5]).name.split("#")[0]).exists()

    # the dashboard's run page draws it like any other run
    view = from_run_folder(folder, 500)
    assert [p["phase"] for p in view["phases"]] == ["loading", "spin-up", "free-roll", "braking", "stopping", "done"]
    assert max(v for v in view["series"]["shoe_c"] if v is not None) == pytest.approx(original["thermocouples"]
                                                                                      ["shoe_c"].max(), abs=1.0)


def _with_zone(sim_map: Path, tmp_path: Path, zone: object) -> Path:
    if not zone:
        return sim_map
    path = tmp_path / "legacy-zone.toml"
    path.write_text(sim_map.read_text() + f'\n[clock]\ntimezone = "{zone}"\n')
    return path


@pytest.mark.long(cores=1.5)   # CPU-s / wall s, serially (bench/suite_cpu.py)
def test_analyze_gives_the_same_fit(sim_runs: dict, sim_map: Path, tmp_path: Path) -> None:
    folders = []
    for wheel, run in sim_runs.items():
        _, folder, _ = _import(run, wheel, sim_map, tmp_path / wheel, thermocouples="lvm", camera="jpeg")
        folders.append(folder)
    fits = []
    for runs, out in ((list(sim_runs.values()), tmp_path / "fit-original"), (folders, tmp_path / "fit-imported")):
        done = run_main("analyze", *runs, "--out", out, "--json")
        assert done.returncode == 0, done.stderr
        fits.append(json.loads(done.stdout))
    original, imported = fits
    # The lumped model is under-determined (spec §4.1: "one good solution"), so single coefficients may
    # trade against each other; what the fit says of the wheel (its error, its steady state, its
    # maximum-tyre response) must not change. (The original logs each image when it noticed it, the
    # import when it was taken: a second or two apart under load, which moves the fit a little.)
    assert imported["rmse_pct"]["overall"] == pytest.approx(original["rmse_pct"]["overall"], abs=0.05)
    for wheel in sim_runs:
        for body, value in original["steady_state_2500w"][wheel].items():
            assert imported["steady_state_2500w"][wheel][body] == pytest.approx(value, rel=0.02), (wheel, body)
        # of the maximum-tyre response (spec §5) its gain; τ1 and τ2 trade against each other too
        assert imported["max_tyre"][wheel]["K_w_per_c"] == pytest.approx(original["max_tyre"][wheel]["K_w_per_c"],
                                                                         rel=0.05)

"""The physical plant (plc_sim.physical): its energy balance, its calibration to the published model,
the ways it is not the model, the run folders `python -m plc_sim synth` writes from it, and the
model's fit of its runs (a nonzero error, the brake's sign turning between 1 and 4 kW)."""

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from plc_sim.physical import BODIES, PhysicalThermal, physical_parameters, protocol_end
from plc_sim.plant import Plant
from rig_daq.analysis.fit import Problem, fit_lsq
from rig_daq.analysis.runs import load_run, power_average
from rig_daq.schema import RunMeta
from rig_daq.thermal import all_wheels, wheel_model
from tests.conftest import ROOT, rig_daq

HOUR = 3600.0


def _lumped_protocol_end(wheel: str, power_w: float, ambient_c: float = 25.0) -> dict[str, float]:
    """The published model through spec §2's protocol (4 h free roll from ambient, 4 h braking)."""
    model = wheel_model(wheel)
    t = [0.0, 4 * HOUR, 8 * HOUR]
    end = model.simulate_array(t, [0.0, power_w, power_w], initial_c=[ambient_c] * len(model.states),
                               ambient_c=ambient_c)[-1]
    return dict(zip(model.states, map(float, end), strict=True))


def _physical_protocol(wheel: str, power_w: float, seed: int = 0, nominal: bool = True,
                       step_s: float = 60.0) -> PhysicalThermal:
    plant = PhysicalThermal(wheel, 25.0, seed=seed, nominal=nominal)
    for k in range(int(8 * HOUR / step_s)):
        plant.step(step_s, power_w if k * step_s >= 4 * HOUR else 0.0, 1.0)
    return plant


@pytest.mark.parametrize("wheel", all_wheels())
def test_the_nominal_plant_ends_the_protocol_within_3_pct_of_the_published_rise(wheel):
    lumped = _lumped_protocol_end(wheel, 2500.0)
    plant = _physical_protocol(wheel, 2500.0)
    for body in ("beam", "shoe", "rim", "tyre"):
        rise, want = plant.temperature(body) - 25.0, lumped[body] - 25.0
        assert rise == pytest.approx(want, rel=0.03), (wheel, body, rise, want)
    beam, shoe, rim, tyre = protocol_end(physical_parameters(wheel))   # the calibration's own figure agrees
    assert shoe == pytest.approx(plant.temperature("shoe"), abs=0.5)


def test_the_energy_balance_closes_over_a_whole_test_with_the_labs_drift():
    plant = _physical_protocol("dual-steel", 3000.0, seed=3, nominal=False, step_s=10.0)
    plant.heat("tyre", 5.0)                  # a drill's step is outside the balance, and said so
    for _ in range(360):
        plant.step(10.0, 3000.0, 1.0)
    b = plant.balance()
    assert b["in_j"] > 3000.0 * 4 * HOUR
    assert abs(b["residual_j"]) < 1e-3 * b["in_j"], b
    assert b["stored_j"] > 0 and b["lost_j"] > 0.5 * b["in_j"]
    assert plant.ambient_c != 25.0            # the lab's air drifted


def test_it_is_not_the_model_radiation_and_the_shoes_lag():
    """Below the 2.5 kW operating point the brake runs hotter than the linear model, above it cooler
    (radiation, T⁴); early in braking the shoe lags the friction surface (the drum)."""
    for power, hotter in ((1000.0, True), (4000.0, False)):
        plant = _physical_protocol("dual-steel", power)
        lumped = _lumped_protocol_end("dual-steel", power)
        assert (plant.temperature("shoe") > lumped["shoe"]) is hotter, (power, plant.temperature("shoe"), lumped)
    plant, model = PhysicalThermal("dual-steel", 25.0, warm=True, nominal=True), wheel_model("dual-steel")
    start = model.steady_temperatures(0.0, 25.0)
    for _ in range(15):
        plant.step(60.0, 2500.0, 1.0)
    lumped = model.simulate_array([0.0, 900.0], [2500.0, 2500.0], initial_c=start, ambient_c=25.0)[-1]
    assert plant.temperature("drum") > lumped[model.states.index("shoe")] > plant.temperature("shoe") + 10
    assert plant.max_tyre_c == plant.temperature("bead") != plant.temperature("tyre")


def test_the_lab_is_seeded_and_nominal_turns_it_off():
    a, b = PhysicalThermal("single-steel", 25.0, seed=4), PhysicalThermal("single-steel", 25.0, seed=4)
    c = PhysicalThermal("single-steel", 25.0, seed=5)
    assert a.parameters == b.parameters != c.parameters
    assert PhysicalThermal("single-steel", 25.0, nominal=True).parameters == physical_parameters("single-steel")
    with pytest.raises(ValueError, match="--dof"):
        Plant("dual-steel", dof=5, plant="physical")
    with pytest.raises(ValueError, match="unknown plant"):
        Plant("dual-steel", plant="exact")
    assert len(BODIES) == 6


def synth(*args):
    return subprocess.run([sys.executable, "-m", "plc_sim", "synth", *map(str, args)], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)


def test_synth_writes_a_run_folder_of_the_schema_naming_its_plant(tmp_path):
    done = synth("--plant", "physical", "--wheel", "single-aluminium", "--power", 3000, "--seed", 2, "--out", tmp_path)
    assert done.returncode == 0, done.stderr
    [folder] = tmp_path.iterdir()
    meta = RunMeta.from_json(json.loads((folder / "run.json").read_text()))
    assert meta.plant == "physical" and meta.source == "synthetic" and meta.outcome == "completed"
    assert (meta.durations_h.free_roll, meta.durations_h.braking) == (4.0, 4.0)
    tcs = pd.read_csv(folder / "thermocouples.csv")
    assert tcs["t_s"].iloc[-1] == pytest.approx(8 * HOUR) and tcs["cold_junction_c"].nunique() > 100  # the air drifts
    before = {p: p.read_bytes() for p in folder.iterdir() if p.is_file()}
    again = synth("--plant", "physical", "--wheel", "single-aluminium", "--power", 3000, "--seed", 2, "--out", tmp_path)
    assert again.returncode == 1 and "exists; nothing written" in again.stderr
    assert {p: p.read_bytes() for p in folder.iterdir() if p.is_file()} == before
    for bad, words in ((["--power", "4500"], "--power must be in (0, 4000] W"),
                       (["--power", "2000", "--nominal", "--plant", "lumped"], "--nominal: use it with --plant"),
                       (["--power", "2000", "--braking-h", "0"], "--braking-h must be > 0"),
                       (["--power", "2000", "--plant", "exact"], "invalid choice: 'exact'"),
                       (["--power", "2000", "--ambient", "1000"], "the simulated lab's air must be within"),
                       (["--power", "2000", "--seed", "-1"], "the simulator's seed is a whole number"),
                       (["--power", "2000", "--id", "../up"], "--id must be a plain name")):
        r = synth("--wheel", "dual-steel", "--out", tmp_path / "bad", *bad)
        assert r.returncode == 2 and words in r.stderr, (bad, r.stderr)
    assert not (tmp_path / "bad").exists()
    (tmp_path / "a-file").write_text("kept")
    r = synth("--wheel", "dual-steel", "--power", 2000, "--out", tmp_path / "a-file")
    assert r.returncode == 2 and "not a folder" in r.stderr and (tmp_path / "a-file").read_text() == "kept"


@pytest.mark.parametrize("bad, words", [(("--ambient", "99"), "the simulated lab's air must be within"),
                                        (("--seed", "-1"), "the simulator's seed is a whole number")])
def test_a_simulated_run_refuses_a_lab_it_cannot_simulate_before_anything_is_made(cli, tmp_path, bad, words):
    done = cli("run", "--sim", *bad, "--wheel", "dual-steel", "--power", "2000", "--out", tmp_path / "x")
    assert done.returncode == 2 and words in done.stderr   # not a scan loop's traceback
    assert "Traceback" not in done.stderr
    assert not (tmp_path / "x").exists()


@pytest.fixture(scope="module")
def one_wheel(tmp_path_factory):
    """dual-steel at 1–4 kW on the physical plant, the lab's drift and variation on, full protocol."""
    data = tmp_path_factory.mktemp("physical")
    from plc_sim.synth import synthesize_run

    return [synthesize_run(data, "dual-steel", p, plant="physical", seed=k, step_s=30.0, free_roll_h=4.0)
            for k, p in enumerate((1000.0, 2000.0, 3000.0, 4000.0))]


def test_the_models_fit_of_the_physical_plant_errs_and_its_brake_error_turns_sign(one_wheel):
    runs = [load_run(f) for f in one_wheel]
    problem = Problem(power_average(runs))
    result = fit_lsq(problem)
    assert problem.single_wheel and result.rmse_pct > 1.0      # the lumped plant's fit reaches ~0.1 %
    ends = {}
    for run in runs:
        target = problem.weights.averages(run.measured)
        model = problem.simulate(result.parameters["dual-steel"], run.t_s, run.power_w, target[:, 0], run.ambient_c)
        ends[run.requested_w] = float(model[1, -1] - target[1, -1])   # the brake, model − plant, at the end
    assert ends[1000.0] < 0 < ends[4000.0], ends


def test_analyze_fits_one_wheels_runs_and_names_their_plant(one_wheel, tmp_path):
    out = tmp_path / "report"
    done = rig_daq("analyze", *one_wheel, "--out", out, "--json")
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["single_wheel"] == "dual-steel" and set(summary["rmse_pct"]) == {"overall", "dual-steel"}
    assert set(summary["plants"].values()) == {"physical"} and len(summary["plants"]) == 4
    report = (out / "report.md").read_text()
    assert "One wheel's runs (dual-steel): the parameters spec §4.2 shares across wheels" in report
    assert f"{one_wheel[0].name} (physical plant)" in report
    assert np.isfinite(summary["rmse_pct"]["overall"]) and summary["rmse_pct"]["overall"] > 1.0


def test_the_live_prediction_of_the_brake_trip_on_the_physical_plant_is_within_10_pct(tmp_path):
    """The dashboard's prediction (the published model from the measured state, 30 min into braking)
    against when the physical plant's brake crosses 300 °C, on four of the lab's days."""
    from bench.fidelity import trip_predictions
    from plc_sim.synth import synthesize_run

    runs = [load_run(synthesize_run(tmp_path, "dual-cfrp", 4000.0, plant="physical", seed=seed, step_s=30.0,
                                    free_roll_h=4.0)) for seed in range(4)]
    trips = trip_predictions(runs)
    assert len(trips) == 4 and {t["limit"] for t in trips.values()} == {"brake"}
    for run, trip in trips.items():
        assert trip["predicted_limit"] == "brake" and abs(trip["error_pct"]) < 10, (run, trip)

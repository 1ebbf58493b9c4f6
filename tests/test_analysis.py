"""Analysis: run folders → power-averaged curves → joint fit → report (spec §4.2)."""

import json

import numpy as np
import pytest

from rig_daq.analysis.campaign import grid_problems, weights_campaign
from rig_daq.analysis.fit import Problem, Weights, fit_anneal, fit_lsq
from rig_daq.analysis.report import fit_max_tyre
from rig_daq.analysis.runs import AnalysisError, load_run, power_average
from rig_daq.thermal import WheelModel, max_tyre_model, wheel_parameters
from rig_testdata.synth import synthesize_run

pytestmark = pytest.mark.usefixtures("compiled_fit")   # its fits anneal: on the session's one compile

WHEELS = ("dual-steel", "dual-aluminium", "single-steel", "single-aluminium")
POWERS = (1000, 2000, 3000, 4000)


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    """The 16 tests on the lumped plant, by name: the fit recovers the plant exactly (model-exact checks;
    tests/plc_sim/test_physical.py fits the physical plant's)."""
    data = tmp_path_factory.mktemp("runs")
    return [synthesize_run(data, w, p, seed=i, plant="lumped")
            for i, (w, p) in enumerate((w, p) for w in WHEELS for p in POWERS)]


@pytest.fixture(scope="module")
def problem(folders):
    return Problem(power_average([load_run(f) for f in folders]))


def truth(problem):
    """The plant's own parameters in the fit's coordinates: the noise floor."""
    params = {w: wheel_parameters(w) for w in problem.wheels}
    first = params[WHEELS[0]]
    x = [getattr(params[n.split(":")[0]], n.split(":")[1]) if ":" in n else getattr(first, n) for n in problem.names]
    return problem.scale(np.array(x))


def test_runs_are_aligned_to_brake_on_on_a_30s_grid(folders):
    run = load_run(folders[0])
    assert run.t_s[0] == 0 and np.all(np.diff(run.t_s) == 30.0) and run.t_s[-1] == pytest.approx(4 * 3600)
    assert run.power_w[0] == pytest.approx(1000.0, rel=0.01) and run.power_w[-1] > run.power_w[0]  # spec §2 drift
    assert run.measured["shoe"][0] < 40 < run.measured["shoe"][-1]


def test_lsq_reaches_the_noise_floor_and_the_plant_steady_state(problem):
    floor = problem.rmse(truth(problem))
    result = fit_lsq(problem)
    assert abs(result.rmse_pct - floor) < 0.5
    for w, params in result.parameters.items():
        fitted = WheelModel(params).steady_state(2500.0)["temperature_c"]
        plant = WheelModel(wheel_parameters(w)).steady_state(2500.0)["temperature_c"]
        for body in fitted:
            assert fitted[body] == pytest.approx(plant[body], abs=2.0), (w, body)


def test_anneal_is_reproducible_for_a_seed(problem):
    short = dict(t0_sim=1.0, decay=1e-2)      # the spec schedule (§4.2) (T0 1000, d 5e-4) runs in bench/fit.py
    a, b = fit_anneal(problem, seed=7, **short), fit_anneal(problem, seed=7, **short)
    c = fit_anneal(problem, seed=8, **short)
    assert a.rmse_pct == b.rmse_pct and np.array_equal(a.u, b.u)
    assert c.rmse_pct != a.rmse_pct
    start = problem.rmse(np.random.default_rng(7).uniform(0, 1, len(problem.names)))
    assert a.rmse_pct < start / 3


def test_weight_search_finds_the_plants_weighting(folders, dask_scheduler):
    wheels = power_average([load_run(f) for f in folders])
    # the plant's (0.2, 1.0) against W_b 0.3 and W_r 0.2, 0.3 on the cluster, and W_b 0.1 here
    fits = weights_campaign(grid_problems(wheels, 4, grid=(0.2, 0.3, 1.0)), scheduler=dask_scheduler)
    (wb, wr), result = min(fits.items(), key=lambda item: item[1].rmse_pct)
    assert (wb, wr) == (0.2, 1.0) and len(fits) == 9
    assert result.rmse_pct < fit_lsq(Problem(wheels, weights=Weights(0.1, 1.0))).rmse_pct


def test_max_tyre_second_order_fit_recovers_spec5(problem):
    for w, data in problem.wheels.items():
        got = fit_max_tyre(data.t_s, data.measured["tyre_max"] - data.measured["tyre_max"][0], data.power_w)
        want = max_tyre_model(w)
        assert got["K_w_per_c"] == pytest.approx(want.K_w_per_c, rel=0.05), w
        assert got["tau1_s"] == pytest.approx(want.tau1_s, rel=0.1), w


def test_five_dof_fit_runs(problem):
    five = Problem(problem.wheels, dof=5)
    result = fit_lsq(five)
    assert result.rmse_pct < 1.0 and set(result.parameters["dual-steel"].as_dict()) >= {"U_vs", "C_v"}


def test_analyze_cli_writes_report_and_json(folders, tmp_path, cli):
    out = tmp_path / "report"
    done = cli("analyze", *folders, "--out", out, "--json")
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert {"method", "rmse_pct", "parameters", "steady_state_2500w", "weights", "fit_s"} <= set(summary)
    assert summary["method"] == "lsq" and set(summary["rmse_pct"]) == {"overall", *WHEELS}
    assert set(summary["parameters"]["dual-steel"]) >= {"U_ba", "U_sr", "C_t", "Q_hysteresis"}
    assert set(summary["cfrp"]) == {"dual-cfrp", "single-cfrp"}
    assert set(summary["rmse_pct_by_power"]["single-steel"]) == {"1000W", "2000W", "3000W", "4000W"}
    for name in ("report.md", "summary.json", "heat_flows.png", "fit_dual-steel.png"):
        assert (out / name).stat().st_size > 0
    assert "![fit_dual-steel](fit_dual-steel.png)" in (out / "report.md").read_text()


def test_bad_input_is_refused_and_nothing_written(folders, tmp_path, cli):
    def analyze(*args):
        return cli("analyze", *args, "--out", tmp_path / "out")
    not_a_run = tmp_path / "photos"
    not_a_run.mkdir()
    r = analyze(not_a_run)
    assert r.returncode == 2 and "no run can be fitted" in r.stderr and "not a run folder" in r.stderr
    r = analyze(folders[0].parent)
    assert r.returncode == 2 and "run folders: pass them" in r.stderr
    r = analyze(not_a_run, "--method", "anneal", "--solutions", "2")   # refused before a cluster starts
    assert r.returncode == 2 and "no run can be fitted" in r.stderr and "no readable run.json" in r.stderr
    assert "cluster" not in r.stderr.lower()
    assert not (tmp_path / "out").exists()
    free_roll_only = synthesize_run(tmp_path / "short", "dual-steel", 1000, free_roll_h=0.5, braking_h=0.001)
    with pytest.raises(AnalysisError, match="braking phase"):
        load_run(free_roll_only)


def test_the_fast_cost_agrees_with_the_plain_one(problem, folders):
    from rig_daq.analysis.fastcost import FastCost

    rng = np.random.default_rng(11)
    for dof, prob in ((4, problem), (5, Problem(power_average([load_run(f) for f in folders[:8]]), dof=5))):
        fast = FastCost(prob)
        for _ in range(5):
            u = rng.uniform(0.0, 1.0, len(prob.names))
            assert fast.rmse(u) == pytest.approx(prob.rmse(u), rel=1e-10), dof
            for k in (0, len(prob.names) - 1):              # a shared and a per-wheel move
                moved = u.copy()
                moved[k] = rng.uniform()
                cost, _ = fast.trial(moved, k)
                assert cost == pytest.approx(prob.rmse(moved), rel=1e-10), (dof, k)


@pytest.mark.parametrize("seed", [3, 4])
def test_fast_annealing_gives_the_reference_answer_for_a_seed(problem, seed):
    from rig_daq.analysis.fit import anneal_once

    short = dict(t0_sim=1.0, decay=2e-2)                    # ~1,000 moves: the reference takes seconds
    fast, plain = anneal_once(problem, seed=seed, **short), anneal_once(problem, seed=seed, fast=False, **short)
    assert np.array_equal(fast.u, plain.u) and fast.rmse_pct == pytest.approx(plain.rmse_pct, rel=1e-10)


def test_drill_runs_are_left_out_and_each_length_is_fitted_whole(folders, tmp_path, cli):
    """`rig-daq analyze runs/*` with a drill run among them (braking 60 s) and runs of 0.5 h beside
    the 4 h ones: the drill run is left out with its reason, and the 4 h curves are not cut to 0.5 h."""
    data = tmp_path / "more"
    drill = synthesize_run(data, "dual-steel", 2500, seed=90, free_roll_h=0.5, braking_h=60 / 3600)
    half = [synthesize_run(data, w, 3000, seed=91 + i, free_roll_h=0.5, braking_h=0.5)
            for i, w in enumerate(("dual-steel", "single-steel"))]
    sensor = synthesize_run(data, "single-steel", 2500, seed=95, free_roll_h=0.5, braking_h=0.5)
    for folder, fired, outcome in ((sensor, {"fault": "beam-freeze@braking+5m", "t_s": 2100.0, "spoils": ["beam_c"]},
                                    "completed"),
                                   (half[1], {"fault": "drive-fault@braking+30m", "t_s": 3600.0, "spoils": []},
                                    "aborted")):
        meta = json.loads((folder / "run.json").read_text())   # as a drilled run.json says it
        (folder / "run.json").write_text(json.dumps({**meta, "drills": [fired["fault"]], "drills_fired": [fired],
                                                     "outcome": outcome}))
    metas = {f: json.loads((f / "run.json").read_text()) for f in folders}
    four = [f for f, m in metas.items() if m["wheel"] in ("dual-steel", "single-steel")
            and m["setpoints"]["braking_power_w"] == 2000]
    assert len(four) == 2
    out = cli("analyze", drill, sensor, *half, *four, "--out", tmp_path / "out", "--json")
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    left, spoiled = summary["skipped"]
    assert left["run"] == str(drill) and "the braking phase lasts only" in left["reason"]
    assert spoiled["run"] == str(sensor) and "the drill beam-freeze@braking+5m at 2100.0 s made its beam_c wrong" \
        in spoiled["reason"]                                             # a sensor drill's data are not a wheel's
    [stopped] = summary["stopped_by_drill"]                              # a drill stopped it, its data sound: fitted
    assert stopped["run"] == half[1].name and stopped["drills"] == "drive-fault@braking+30m at 3600.0 s"
    assert f"left out: {drill}" in out.stderr and out.stderr.count(str(drill)) == 1   # the path once
    lengths = summary["braking_h"]
    assert lengths["dual-steel, 4 h"] == pytest.approx(4.0, abs=0.01), lengths
    assert lengths["dual-steel, 0.5 h"] == pytest.approx(0.5, abs=0.01), lengths
    assert summary["max_tyre"]["dual-steel, 4 h"]["on_bound"] == []          # τ1 was on 50,000 s when cut
    report = (tmp_path / "out" / "report.md").read_text()
    assert "## Runs left out" in report and drill.name in report
    assert "| U_ba | W/°C |" in report and "| C_s | J/°C |" in report and "| Q_hysteresis | W |" in report
    assert "## Runs a drill stopped, fitted up to the stop" in report and f"| {half[1].name} | drive-fault" in report
    behind = report.split("## The runs behind each curve")[1].split("\n## ")[0]
    assert all(f.name in behind for f in four) and half[1].name in behind
    assert "## RMSE per braking power" in report and "| dual-steel, 4 h | " in report
    assert "## CFRP what-if" in report and "dual-cfrp: not built, needs a fit of dual-aluminium" in report

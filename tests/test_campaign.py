"""Fit campaigns on a real Dask cluster on loopback: a scheduler and two workers started with
distributed's own command line. A campaign gives the same solutions on the lab's cluster, on a
local one and serially; a worker killed mid-campaign costs nothing but time; an unreachable
scheduler is said within seconds, with nothing written."""

import json
import subprocess
import sys

import numpy as np
import pytest

from rig_daq.analysis.campaign import CONNECT_TIMEOUT_S, anneal_campaign, grid_problems, weights_campaign
from rig_daq.analysis.fit import Problem, anneal_once, fit_lsq
from rig_daq.analysis.runs import load_run, power_average
from rig_testdata.synth import synthesize_run
from tests.conftest import dask_cluster, free_port

pytestmark = pytest.mark.usefixtures("compiled_fit")   # its fits anneal: on the session's one compile

WHEELS = ("dual-steel", "dual-aluminium", "single-steel", "single-aluminium")
SHORT = {"t0_sim": 1.0, "decay": 2e-2}          # ~1,000 moves a solution (the spec schedule (§4.2) is in bench/fit.py)


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    data = tmp_path_factory.mktemp("runs")
    return [synthesize_run(data, w, p, seed=i) for i, (w, p) in enumerate((w, p) for w in WHEELS for p in (1000, 3000))]


@pytest.fixture(scope="module")
def problem(folders):
    return Problem(power_average([load_run(f) for f in folders]))


@pytest.fixture
def own_cluster():
    """A cluster of the test's own: one of its workers is killed."""
    with dask_cluster() as made:
        yield made


@pytest.mark.long(cores=1.6)   # CPU-s / wall s, serially (bench/suite_cpu.py)
def test_a_campaign_is_the_same_on_the_cluster_locally_and_serially(problem, dask_scheduler):
    address = dask_scheduler
    seeds = list(range(10, 14))   # two a worker
    remote = anneal_campaign(problem, seeds, scheduler=address, **SHORT)
    local = anneal_campaign(problem, seeds, workers=2, **SHORT)
    serial = [anneal_once(problem, s, **SHORT) for s in seeds]
    for r, lo, s in zip(remote, local, serial, strict=True):
        assert np.array_equal(r.u, s.u) and np.array_equal(lo.u, s.u) and r.rmse_pct == s.rmse_pct
    grid = grid_problems(problem.wheels, 4, grid=(0.2, 1.0))
    fits = weights_campaign(grid, scheduler=address)                  # --weights search: one lsq fit per pair
    assert set(fits) == {(0.2, 0.2), (0.2, 1.0), (1.0, 0.2), (1.0, 1.0)}
    for pair, fit in fits.items():   # BLAS sums in another order with a worker's one thread: equal to ~1e-7
        here = fit_lsq(grid[pair])
        assert np.allclose(fit.u, here.u, rtol=1e-5, atol=1e-9) and fit.rmse_pct == pytest.approx(here.rmse_pct), pair


@pytest.mark.long
def test_a_worker_killed_mid_campaign_costs_only_time(problem, own_cluster):
    address, workers = own_cluster
    seeds = list(range(20, 24))
    longer = {"t0_sim": 1.0, "decay": 1e-3}          # ~21,000 moves: a fraction of a second a solution
    killed = []

    def kill_after_the_first(done, total):          # mid-campaign for certain: one solution in, three to go
        if not killed:
            killed.append(workers[0].poll() is None)
            workers[0].kill()
            workers[0].wait(10)
    results = anneal_campaign(problem, seeds, scheduler=address, progress=kill_after_the_first, **longer)
    assert killed == [True], "the worker was not alive to be killed mid-campaign"
    serial = [anneal_once(problem, s, **longer) for s in seeds]
    assert all(np.array_equal(r.u, s.u) for r, s in zip(results, serial, strict=True))


@pytest.mark.waits   # a connect timeout waited out: ~8 s, little CPU
def test_an_unreachable_scheduler_is_said_within_seconds_and_nothing_is_written(folders, tmp_path):
    out = subprocess.run([sys.executable, "-m", "rig_daq", "analyze", *map(str, folders), "--out", str(tmp_path / "r"),
                          "--method", "anneal", "--solutions", "4", "--scheduler", f"tcp://127.0.0.1:{free_port()}"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 1 and "cannot reach the Dask scheduler at tcp://127.0.0.1:" in out.stderr, out.stderr
    assert f"within {CONNECT_TIMEOUT_S:g} s" in out.stderr and not (tmp_path / "r").exists()   # gave up at its timeout


@pytest.mark.long
def test_a_campaign_through_the_cli_on_the_cluster_and_its_report(folders, problem, dask_scheduler, tmp_path):
    address = dask_scheduler
    out = subprocess.run([sys.executable, "-m", "rig_daq", "analyze", *map(str, folders), "--out", str(tmp_path / "r"),
                          "--method", "anneal", "--solutions", "2", "--seed", "5", "--scheduler", address],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "solutions: 2/2 done" in out.stderr and "ETA" in out.stderr        # progress, off a terminal
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    campaign = summary["campaign"]
    assert [s["seed"] for s in campaign["solutions"]] == [5, 6]
    # the first against the spec schedule (§4.2) here (the cluster equals serial seed for seed: above)
    assert campaign["solutions"][0]["rmse_pct"] == round(anneal_once(problem, 5).rmse_pct, 4)
    assert campaign["best"]["rmse_pct"] == min(s["rmse_pct"] for s in campaign["solutions"])
    assert summary["rmse_pct"]["overall"] == pytest.approx(campaign["best"]["rmse_pct"], abs=1e-4)
    assert set(campaign["spread"]) == set(Problem(power_average([load_run(f) for f in folders])).names)
    report = (tmp_path / "r" / "report.md").read_text()
    assert "## Annealing campaign: 2 solutions" in report and "campaign_spread.png" in report
    assert (tmp_path / "r" / "campaign_spread.png").stat().st_size > 5000

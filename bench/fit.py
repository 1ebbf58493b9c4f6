"""Wall time of one joint four-wheel fit by each method, on simulated run folders of the four
tested wheels at 1, 2, 3 and 4 kW (plant on the published parameters, sensor noise on).

Prints each method's wall time and overall RMSE, the noise floor (the plant's own parameters),
anneal/lsq RMSE ratio (target ≤ 1.5), and both against the dissertation's figure of about one
minute per annealing solution in MATLAB (target: lsq under 2 s); then one annealing solution with
the plain cost (Problem.rmse, the code before fastcost.py) against the fast one, same seed, same
run: their times, the ratio (target ≥ 10×), against MATLAB (target ≥ 20×), and whether they agree;
then the wall time of a campaign of N solutions on a local Dask cluster of this machine's cores
(spec §4.2 ran 100), against N one-at-a-time solutions and against MATLAB's N minutes; then the
first fit of a fresh install, each in a new process: with an empty numba cache (cold), again on
that cache (warm, the baseline), and on a new cache built ahead by `python -m
rig_daq.analysis.fastcost` (as the lab's service does at start-up); goal: first ≤ 2× warm.

    python bench/fit.py [--seed 1] [--campaign 100] [--first-fit-only]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from rig_daq.analysis.campaign import anneal_campaign, progress_bar
from rig_daq.analysis.fastcost import FastCost
from rig_daq.analysis.fit import Problem, anneal_once, fit_anneal, fit_lsq
from rig_daq.analysis.runs import load_run, power_average
from rig_daq.thermal import WheelModel, wheel_parameters
from rig_testdata.synth import synthesize_run

MATLAB_ANNEAL_S = 60.0
# one annealing solution in a process of its own: the seconds from the problem made to the answer
FIRST_FIT = """
import sys, time
from pathlib import Path
from rig_daq.analysis.fit import Problem, anneal_once
from rig_daq.analysis.runs import load_run, power_average
problem = Problem(power_average([load_run(p) for p in sorted(Path(sys.argv[1]).iterdir()) if p.is_dir()]))
start = time.perf_counter()
anneal_once(problem, seed=1)
print(time.perf_counter() - start)
"""
WHEELS = ("dual-steel", "dual-aluminium", "single-steel", "single-aluminium")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--restarts", type=int, default=3, help="annealing solutions (best kept)")
    parser.add_argument("--campaign", type=int, default=100, metavar="N", help="solutions in the Dask campaign")
    parser.add_argument("--first-fit-only", action="store_true", help="only the first fit of a fresh install")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as data:
        start = time.perf_counter()
        folders = [synthesize_run(data, w, p, seed=i)
                   for i, (w, p) in enumerate((w, p) for w in WHEELS for p in (1000, 2000, 3000, 4000))]
        made = time.perf_counter() - start
        problem = Problem(power_average([load_run(f) for f in folders]))
        first_fit(Path(data))
    if args.first_fit_only:
        return
    truth = {w: wheel_parameters(w) for w in WHEELS}
    x = [getattr(truth[n.split(":")[0]], n.split(":")[1]) if ":" in n else getattr(truth[WHEELS[0]], n)
         for n in problem.names]
    floor = problem.rmse(problem.scale(np.array(x)))
    lsq = fit_lsq(problem)
    anneal = fit_anneal(problem, seed=args.seed, restarts=args.restarts)
    print(f"data: 16 simulated runs (4 wheels × 1–4 kW, 4 h braking) made in {made:.1f} s; noise floor "
          f"{floor:.3f} % RMSE")
    for r in (lsq, anneal):
        worst = max(abs(WheelModel(p).steady_state(2500.0)["temperature_c"][b] -
                        WheelModel(truth[w]).steady_state(2500.0)["temperature_c"][b])
                    for w, p in r.parameters.items() for b in ("beam", "shoe", "rim", "tyre"))
        solutions = max(len(r.solutions), 1)
        per_solution = r.fit_s / solutions
        print(f"{r.method:6s}: {r.fit_s:6.2f} s ({solutions} solution{'s' if solutions > 1 else ''}, "
              f"{per_solution:.2f} s each), RMSE {r.rmse_pct:.3f} %, worst 2.5 kW steady-state error {worst:.2f} °C; "
              f"{MATLAB_ANNEAL_S / per_solution:.1f}× faster per solution than MATLAB's ~{MATLAB_ANNEAL_S:.0f} s")
    print("annealing solutions (seeds " + ", ".join(str(args.seed + k) for k in range(args.restarts)) + "): RMSE "
          + ", ".join(f"{e:.3f} % (×{e / lsq.rmse_pct:.2f})" for e in anneal.solutions))
    print(f"lsq under 2 s: {'yes' if lsq.fit_s < 2 else 'NO'}; best anneal/lsq RMSE ratio "
          f"{anneal.rmse_pct / lsq.rmse_pct:.2f} (target ≤ 1.5)")
    start = time.perf_counter()
    FastCost(problem).rmse(np.full(len(problem.names), 0.5))      # compiles, or loads the cached build
    compiled = time.perf_counter() - start
    fast = anneal_once(problem, seed=args.seed)
    plain = anneal_once(problem, seed=args.seed, fast=False)
    same = "the same answer" if np.array_equal(fast.u, plain.u) else \
        f"different answers (RMSE {fast.rmse_pct:.4f} % against {plain.rmse_pct:.4f} %)"
    print(f"one annealing solution, seed {args.seed}, {fast.evaluations} evaluations: plain cost {plain.fit_s:.1f} s, "
          f"fast cost {fast.fit_s:.2f} s → {plain.fit_s / fast.fit_s:.1f}× (target ≥ 10×), "
          f"{MATLAB_ANNEAL_S / fast.fit_s:.0f}× MATLAB's ~{MATLAB_ANNEAL_S:.0f} s (target ≥ 20×, ≤ 3 s); {same}; "
          f"numba build or cache load {compiled:.1f} s once")
    if args.campaign:
        seeds = list(range(args.seed, args.seed + args.campaign))
        start = time.perf_counter()
        results = anneal_campaign(problem, seeds, workers=os.cpu_count(), progress=progress_bar("solutions"))
        wall = time.perf_counter() - start
        rmse = [r.rmse_pct for r in results]
        serial = args.campaign * fast.fit_s
        print(f"campaign of {args.campaign} solutions on a local Dask cluster ({os.cpu_count()} worker processes, "
              f"started and stopped in the figure): {wall:.1f} s wall, {serial / wall:.2f}× one-at-a-time "
              f"({serial:.0f} s at {fast.fit_s:.2f} s each), {args.campaign * MATLAB_ANNEAL_S / wall:.0f}× MATLAB's "
              f"~{args.campaign * MATLAB_ANNEAL_S / 60:.0f} min; RMSE best {min(rmse):.3f} %, mean "
              f"{np.mean(rmse):.3f} %, spread {np.std(rmse):.3f} %; first solution equals the serial one: "
              f"{np.array_equal(results[0].u, fast.u)}")


def _fit_in_process(data: Path, cache: Path, ahead: bool = False) -> tuple[float, str]:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    said = ""
    if ahead:
        said = subprocess.run([sys.executable, "-m", "rig_daq.analysis.fastcost"], env=env, capture_output=True,
                              text=True, check=True).stderr.strip()
    done = subprocess.run([sys.executable, "-c", FIRST_FIT, str(data)], env=env, capture_output=True, text=True,
                          check=True)
    return float(done.stdout.split()[-1]), (said or done.stderr.strip())


def first_fit(data: Path) -> None:
    from _timing import machine

    with tempfile.TemporaryDirectory() as caches:
        cold, said = _fit_in_process(data, Path(caches) / "a")
        warm, _ = _fit_in_process(data, Path(caches) / "a")
        ahead, built = _fit_in_process(data, Path(caches) / "b", ahead=True)
    print(f"first annealing fit of a fresh install, each in a new process, {machine()}: cold (numba compiles: "
          f"\"{said}\") {cold:.2f} s, warm (the cache built) {warm:.2f} s → {cold / warm:.2f}× warm; "
          f"after the build ahead (\"{built}\") {ahead:.2f} s → {ahead / warm:.2f}× warm (goal ≤ 2×)")


if __name__ == "__main__":
    main()

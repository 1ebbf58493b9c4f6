"""`rig-daq analyze RUN_DIR... --out DIR`: power-average, fit, report (spec §4.2)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from .output import emit_json, table

if TYPE_CHECKING:   # the fit's modules (scipy, numba) are imported when `analyze` runs, not by every command
    from rig_daq.analysis.fit import FitResult, Weights


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("analyze", help="fit the lumped model to run folders; tables, plots, report.md",
                            description="Braking phases aligned to brake-on on a 30 s grid, power-averaged per "
                                        "wheel, one joint fit across wheels (spec §4.2); one wheel's runs: that "
                                        "wheel's own fit, the shared parameters from it.")
    p.add_argument("runs", nargs="*", type=Path, metavar="RUN_DIR", help="run folders (or --store and --where)")
    p.add_argument("--store", type=Path, action="append", default=[], metavar="DIR",
                   help="pick the runs from this store's catalog (repeatable); with a campaign on Dask the "
                        "workers read their Parquet files themselves")
    p.add_argument("--where", metavar="SQL", help="which stored runs, e.g. \"wheel = 'dual-steel' AND outcome = "
                                                  "'completed'\" (a condition on `rig-daq runs`' view)")
    p.add_argument("--out", required=True, type=Path, metavar="DIR")
    p.add_argument("--method", choices=("lsq", "anneal"), default="lsq")
    p.add_argument("--dof", type=int, choices=(4, 5), default=4)
    p.add_argument("--weights", default="given", metavar="search|WB,WR",
                   help="measured-to-average weightings: 'given' (spec §4: 0.2, 1.0), 'search' (grid "
                        "{0.1…1}², one fit each) or two numbers")
    p.add_argument("--seed", type=int, default=0, help="annealing: the first solution's seed (then seed+1, …)")
    p.add_argument("--solutions", type=int, default=1, metavar="N",
                   help="annealing: a campaign of N seeded solutions on Dask (the best is the fit; spec §4.2 ran 100)")
    p.add_argument("--scheduler", metavar="tcp://HOST:8786",
                   help="run the campaign (and --weights search) on this Dask scheduler; default: a local "
                        "cluster of this machine's cores, started and stopped here")
    p.add_argument("--include-warm-starts", action="store_true",
                   help="fit runs started on a wheel not yet cold too (run.json's warm_start); left out by default")
    p.add_argument("--json", action="store_true")
    p.set_defaults(handler=_analyze, prog=p.prog)


def _best(campaign: list[FitResult], started: float) -> FitResult:
    """A campaign's best solution, carrying the campaign's time and every solution's RMSE."""
    result = min(campaign, key=lambda r: r.rmse_pct)
    result.fit_s, result.solutions = time.perf_counter() - started, [r.rmse_pct for r in campaign]
    return result


def _stored(stores: list[Path], where: str | None) -> list[Path]:
    """The folders of the stored runs ``where`` picks (every run when None), oldest first."""
    from rig_daq.store.catalog import Catalog, QueryError, RunsQuery

    with Catalog(stores) as catalog:
        try:
            result = catalog.runs(RunsQuery(where=where, desc=False, columns=("folder",)))
        except QueryError as exc:
            raise ValueError(f"--where: {exc}") from None
    if not result.rows:
        raise ValueError(f"no stored run in {', '.join(map(str, stores))} matches {where or 'anything'}")
    return [Path(row[0]) for row in result.rows]


def _weights(text: str) -> Weights | None:
    from rig_daq.analysis.fit import Weights, default_weights

    if text == "given":
        return default_weights()
    if text == "search":
        return None
    try:
        wb, wr = (float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--weights must be given, search or WB,WR, got {text!r}") from None
    if not (0 < wb <= 1 and 0 < wr <= 1):
        raise ValueError(f"weights must be in (0, 1], got {wb}, {wr}")
    return Weights(wb, wr, default_weights().reference_c)


def _analyze(args: argparse.Namespace) -> int:
    from rig_daq.analysis.campaign import (
        StoredRuns,
        anneal_campaign,
        anneal_stored,
        grid_problems,
        progress_bar,
        summarise_campaign,
        weights_campaign,
    )
    from rig_daq.analysis.fit import Problem, Weights, default_weights, fit_anneal, fit_lsq
    from rig_daq.analysis.report import summarise, write_report
    from rig_daq.analysis.runs import COMPONENTS, AnalysisError, left_out_words, load_runs, power_average

    weights = _weights(args.weights)
    if args.solutions < 1:
        raise ValueError(f"--solutions must be at least 1, got {args.solutions}")
    if args.method == "lsq" and args.solutions > 1:
        raise ValueError("--solutions is for --method anneal")
    if args.store and args.runs:
        raise ValueError("give run folders or --store with --where, not both")
    if args.where and not args.store:
        raise ValueError("--where selects from a store: give --store DIR")
    if not args.store and not args.runs:
        raise ValueError("give run folders, or --store DIR [--where …]")
    if args.store:
        args.runs = _stored(args.store, args.where)
    distributed = args.scheduler is not None or args.solutions > 1 or weights is None
    if distributed:   # before a cluster starts or a worker reads a file: one clear line (here, load_runs says why)
        from rig_daq.analysis.runs import check_selection

        try:
            check_selection(args.runs, args.include_warm_starts)
        except AnalysisError as exc:
            raise ValueError(str(exc)) from None
    on_workers = bool(args.store) and distributed and weights is not None and args.method == "anneal"
    campaign, seeds, worker = None, list(range(args.seed, args.seed + args.solutions)), None
    if on_workers:   # the workers read the stored runs themselves: the client sends their folders, not data
        started = time.perf_counter()
        stored = StoredRuns(tuple(str(f) for f in args.runs), args.dof, weights, args.include_warm_starts)
        try:
            campaign, problem, worker = anneal_stored(stored, seeds, scheduler=args.scheduler,
                                                      progress=progress_bar("solutions"))
        except AnalysisError as exc:
            raise ValueError(str(exc)) from None
        print(f"the runs were read from the store by the worker at {worker}", file=sys.stderr)
        result = _best(campaign, started)
        searched, runs, wheels = False, args.runs, problem.wheels
    else:
        try:
            runs, skipped = load_runs(args.runs, args.include_warm_starts)
        except AnalysisError as exc:
            raise ValueError(str(exc)) from None
        wheels = power_average(runs)
        try:   # nothing to fit: nothing written
            Problem(wheels, args.dof, weights or default_weights())
        except ValueError as exc:
            said = "; ".join(left_out_words(s) for s in skipped)
            left = f" ({len(skipped)} run(s) left out: {said})" if skipped else ""
            raise ValueError(f"{exc}{left}") from None
        if weights is None:
            print(f"grid search of the weightings over {len(wheels)} wheels, one fit per pair on Dask…",
                  file=sys.stderr)
            fits = weights_campaign(grid_problems(wheels, args.dof), scheduler=args.scheduler,
                                    progress=progress_bar("weight pairs"))
            (wb, wr), _ = min(fits.items(), key=lambda item: item[1].rmse_pct)
            weights, searched = Weights(wb, wr, default_weights().reference_c), True
        else:
            searched = False
        problem = Problem(wheels, args.dof, weights, skipped=tuple(skipped))
        if args.method == "lsq":
            result = fit_lsq(problem)
        elif distributed:
            started = time.perf_counter()
            campaign = anneal_campaign(problem, seeds, scheduler=args.scheduler, progress=progress_bar("solutions"))
            result = _best(campaign, started)
        else:
            result = fit_anneal(problem, seed=args.seed)
    summary = summarise(problem, result, searched)
    if campaign:
        summary["campaign"] = summarise_campaign(problem, campaign, seeds)
    if args.store:
        summary["store"] = {"stores": [str(d) for d in args.store], "where": args.where,
                            "runs": [str(f) for f in args.runs], "read_by_worker": worker}
    write_report(args.out, summary, problem, result, campaign)
    for left in summary["skipped"]:
        print(f"left out: {left_out_words(left)}", file=sys.stderr)
    for warning in summary["warnings"]:
        print(f"warning: {warning}", file=sys.stderr)
    if args.json:
        emit_json(summary)
        return 0
    fitted = sum(len(d.runs) for d in problem.wheels.values())
    wheels_words = (f"one wheel ({problem.wheel_names[0]}: the shared parameters from it)" if problem.single_wheel
                    else f"{len(problem.wheel_names)} wheels")
    print(f"{result.method} fit of {fitted} runs, {wheels_words}: overall RMSE "
          f"{result.rmse_pct:.3f} % in {result.fit_s:.2f} s")
    print(table([(w, *(e[c] for c in COMPONENTS)) for w, e in summary["rmse_pct"].items() if w != "overall"],
                header=("RMSE %", *COMPONENTS)))
    print(table([(w, *(s[c] for c in COMPONENTS)) for w, s in summary["steady_state_2500w"].items()],
                header=("2.5 kW steady °C", *COMPONENTS)))
    print(f"wrote {args.out / 'report.md'}, summary.json and plots")
    return 0

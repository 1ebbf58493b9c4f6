"""`rig-daq analyze RUN_DIR... --out DIR`: power-average, fit, report (SPEC 4.2)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rig_daq.analysis.fit import Problem, Weights, default_weights, fit_anneal, fit_lsq, search_weights
from rig_daq.analysis.report import summarise, write_report
from rig_daq.analysis.runs import COMPONENTS, AnalysisError, load_run, power_average

from .output import emit_json, table


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("analyze", help="fit the lumped model to run folders; tables, plots, report.md",
                            description="Braking phases aligned to brake-on on a 30 s grid, power-averaged per "
                                        "wheel, one joint fit across wheels (SPEC 4.2).")
    p.add_argument("runs", nargs="+", type=Path, metavar="RUN_DIR")
    p.add_argument("--out", required=True, type=Path, metavar="DIR")
    p.add_argument("--method", choices=("lsq", "anneal"), default="lsq")
    p.add_argument("--dof", type=int, choices=(4, 5), default=4)
    p.add_argument("--weights", default="given", metavar="search|WB,WR",
                   help="measured-to-average weightings: 'given' (SPEC 4: 0.2, 1.0), 'search' (grid "
                        "{0.1…1}², one fit each) or two numbers")
    p.add_argument("--seed", type=int, default=0, help="annealing seed")
    p.add_argument("--restarts", type=int, default=1, help="annealing: best of this many seeded solutions")
    p.add_argument("--json", action="store_true")
    p.set_defaults(handler=_analyze, prog=p.prog)


def _weights(text: str) -> Weights | None:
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
    weights = _weights(args.weights)
    runs = []
    for folder in args.runs:
        try:
            runs.append(load_run(folder))
        except AnalysisError as exc:
            inside = [p for p in Path(folder).glob("*/run.json")] if Path(folder).is_dir() else []
            hint = f"; it holds {len(inside)} run folders: pass them ({folder}/*)" if inside else ""
            raise ValueError(f"{exc}{hint}") from None
    wheels = power_average(runs)
    if weights is None:
        print(f"grid search of the weightings over {len(wheels)} wheels…", file=sys.stderr)
        weights, _ = search_weights(wheels, args.dof, progress=lambda wb, wr, e: print(
            f"  W_b {wb:.1f}  W_r {wr:.1f}: {e:.3f} %", file=sys.stderr))
        searched = True
    else:
        searched = False
    problem = Problem(wheels, args.dof, weights)     # ValueError for one wheel only: nothing written
    result = fit_lsq(problem) if args.method == "lsq" else fit_anneal(problem, seed=args.seed,
                                                                              restarts=max(1, args.restarts))
    summary = summarise(problem, result, searched)
    write_report(args.out, summary, problem, result)
    if args.json:
        emit_json(summary)
        return 0
    print(f"{result.method} fit of {len(runs)} runs, {len(wheels)} wheels: overall RMSE "
          f"{result.rmse_pct:.3f} % in {result.fit_s:.2f} s")
    print(table([(w, *(e[c] for c in COMPONENTS)) for w, e in summary["rmse_pct"].items() if w != "overall"],
                header=("RMSE %", *COMPONENTS)))
    print(table([(w, *(s[c] for c in COMPONENTS)) for w, s in summary["steady_state_2500w"].items()],
                header=("2.5 kW steady °C", *COMPONENTS)))
    print(f"wrote {args.out / 'report.md'}, summary.json and plots")
    return 0

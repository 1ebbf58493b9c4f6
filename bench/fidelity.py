"""How good the lumped model is on data it did not make: spec §4.2 and the dissertation's chapter 6,
on the simulator's physical plant (plc_sim.physical) instead of the real wheel; and the plant's
calibration table (its nominal plant against the published model at 2.5 kW, every wheel).

The 16 tests (the four tested wheels × 1, 2, 3, 4 kW, the full protocol) are synthesised on the
physical plant with the lab's drift and day-to-day variation, each with its own seed; they are
power-averaged per wheel and the four-DoF model is fitted to the averages (rig_daq.analysis, as
`rig-daq analyze` fits). Then: RMSE per component and wheel on the averaged curves; the RMSE of
each test simulated at its own power, per braking power (mean and sd over the wheels); the brake's
signed error at the end of braking per power (model − plant, °C); the five-DoF fit's largest shoe
error beside the four-DoF's; and the dashboard's live prediction (rig_daq.prediction, the published
model) on the tests that cross a limit, made 30 min into braking, against the crossing.

    python bench/fidelity.py [--json] [--plot docs/fidelity.png] [--method lsq|anneal]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from statistics import fmean, pstdev

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench._timing import machine  # noqa: E402
from plc_sim.physical import physical_parameters, protocol_end  # noqa: E402
from plc_sim.synth import synthesize_run  # noqa: E402
from rig_daq.analysis.fit import Problem, fit_anneal, fit_lsq, run_errors, wheel_errors  # noqa: E402
from rig_daq.analysis.runs import COMPONENTS, BrakingRun, load_run, power_average  # noqa: E402
from rig_daq.config import PROTOCOL_BRAKE_LIMIT_C, PROTOCOL_TYRE_LIMIT_C  # noqa: E402
from rig_daq.prediction import Predictor  # noqa: E402
from rig_daq.thermal import all_wheels, wheel_model  # noqa: E402
from rig_daq.thermal.parameters import derived_wheels, tested_wheels  # noqa: E402

POWERS_W = (1000.0, 2000.0, 3000.0, 4000.0)
PROTOCOL_H = 4.0            # spec §2: 4 h of free roll, then 4 h of braking
PREDICTED_AT_S = 1800.0     # the live prediction read 30 min into braking
LIMITS_C = {"shoe": PROTOCOL_BRAKE_LIMIT_C, "tyre": PROTOCOL_TYRE_LIMIT_C}


def calibration(power_w: float = 2500.0, ambient_c: float = 25.0) -> dict[str, dict]:
    """Item 3's table: each wheel's nominal physical plant and the published model through the
    protocol from ambient (4 h free roll, 4 h at the operating power), the rise above ambient at the
    end of braking, and the plant's implied drum emissivity."""
    out = {}
    for wheel in all_wheels():
        model = wheel_model(wheel)
        t = [0.0, PROTOCOL_H * 3600, 2 * PROTOCOL_H * 3600]
        end = model.simulate_array(t, [0.0, power_w, power_w], initial_c=[ambient_c] * len(model.states),
                                   ambient_c=ambient_c)[-1]
        pp = physical_parameters(wheel)
        plant = dict(zip(COMPONENTS, protocol_end(pp), strict=True))
        rows = {}
        for c in COMPONENTS:
            want, got = float(end[model.states.index(c)]) - ambient_c, plant[c] - ambient_c
            rows[c] = {"model_rise_c": want, "plant_rise_c": got, "error_pct": 100 * (got - want) / want}
        out[wheel] = {"components": rows, "drum_emissivity": pp.drum_emissivity}
    return out


def synthesise(out: Path, step_s: float) -> tuple[list[BrakingRun], list[BrakingRun]]:
    """The 16 tests, and the tests for the trip prediction: the 16 and each derived wheel at 4 kW."""
    seed, tests, extra = 0, [], []
    for wheel in tested_wheels():
        for power in POWERS_W:
            tests.append(load_run(synthesize_run(out, wheel, power, plant="physical", seed=seed, step_s=step_s,
                                                 free_roll_h=PROTOCOL_H, braking_h=PROTOCOL_H)))
            seed += 1
    for wheel in derived_wheels():
        extra.append(load_run(synthesize_run(out, wheel, POWERS_W[-1], plant="physical", seed=seed, step_s=step_s,
                                             free_roll_h=PROTOCOL_H, braking_h=PROTOCOL_H)))
        seed += 1
    return tests, extra


def _model(problem: Problem, params: dict, run: BrakingRun) -> tuple[np.ndarray, np.ndarray]:
    target = problem.weights.averages(run.measured)
    return target, problem.simulate(params[run.wheel], run.t_s, run.power_w, target[:, 0], run.ambient_c)


def _errors_pct(target: np.ndarray, model: np.ndarray) -> np.ndarray:
    """(4, n − 1): 100·(plant − model)/plant per component, the start (where they agree) left out, as the fit does."""
    return 100.0 * (target[:, 1:] - model[:, 1:]) / target[:, 1:]


def crossing_s(t_s: np.ndarray, values: np.ndarray, limit_c: float) -> float | None:
    """When ``values`` first reach ``limit_c`` (linear between the grid's points), or None."""
    above = np.nonzero(values >= limit_c)[0]
    if above.size == 0:
        return None
    k = int(above[0])
    if k == 0:
        return float(t_s[0])
    a, b = values[k - 1], values[k]
    return float(t_s[k - 1] + (limit_c - a) / (b - a) * (t_s[k] - t_s[k - 1]))


def trip_predictions(runs: list[BrakingRun]) -> dict[str, dict]:
    """The dashboard's prediction at PREDICTED_AT_S into braking for each run that crosses a limit."""
    out = {}
    for run in runs:
        crossed = {s: crossing_s(run.t_s, run.measured[s], LIMITS_C[s]) for s in LIMITS_C}
        crossed = {s: t for s, t in crossed.items() if t is not None}
        if not crossed:
            continue
        first = min(crossed, key=crossed.get)
        k = int(np.searchsorted(run.t_s, PREDICTED_AT_S))
        if crossed[first] <= run.t_s[k]:
            continue   # crossed before the prediction is read: nothing to predict
        predictor = Predictor(run.wheel, LIMITS_C, run.ambient_c)
        m = run.measured
        state = predictor.state(m["beam"][k], m["shoe"][k], m["rim"][k], m["tyre"][k])
        said = predictor.predict(state, float(run.power_w[k]), 24 * 3600.0)
        predicted = None if said["limit_in_s"] is None else float(run.t_s[k]) + said["limit_in_s"]
        out[run.run_id] = {
            "wheel": run.wheel, "power_w": run.requested_w, "limit": {"shoe": "brake", "tyre": "tyre"}[first],
            "predicted_limit": said["limit"], "crossed_h": crossed[first] / 3600,
            "predicted_h": None if predicted is None else predicted / 3600, "made_at_h": float(run.t_s[k]) / 3600,
            "error_pct": None if predicted is None else 100.0 * (predicted - crossed[first]) / crossed[first]}
    return out


def trip_spread(out: Path, step_s: float, days: int = 8) -> dict[str, dict]:
    """The live prediction's error on one tyre trip and one brake trip (4 kW) on the nominal plant and
    over ``days`` of the lab (seeds 100, 101, …)."""
    spread = {}
    for wheel in ("single-aluminium", "dual-cfrp"):
        def error(seed: int, nominal: bool, wheel: str = wheel) -> float | None:
            run = load_run(synthesize_run(out, wheel, POWERS_W[-1], plant="physical", seed=seed, nominal=nominal,
                                          step_s=step_s, free_roll_h=PROTOCOL_H, braking_h=PROTOCOL_H,
                                          run_id=f"spread-{wheel}-{seed}-{'nominal' if nominal else 'lab'}"))
            [trip] = trip_predictions([run]).values() or [{"error_pct": None}]
            return trip["error_pct"]
        errors = [e for e in (error(100 + k, False) for k in range(days)) if e is not None]
        spread[wheel] = {"nominal_pct": error(100, True), "days": days, "crossed": len(errors),
                         "min_pct": min(errors, default=None), "max_pct": max(errors, default=None)}
    return spread


def evaluate(tests: list[BrakingRun], extra: list[BrakingRun], method: str,
             spread: dict[str, dict]) -> tuple[dict, Problem, object]:
    averaged = power_average(tests)
    problem = Problem(averaged)
    result = fit_lsq(problem) if method == "lsq" else fit_anneal(problem, seed=0)
    averaged_rmse = {}
    for wheel, errors in wheel_errors(problem, result.parameters).items():
        target, model = _model(problem, result.parameters, averaged[wheel])
        e = _errors_pct(target, model)
        averaged_rmse[wheel] = {**errors, "overall": float(np.sqrt(np.mean(e * e)))}
    per_power, brake_end = {}, {}
    for power in POWERS_W:
        at = [r for r in tests if r.requested_w == power]
        errors = [run_errors(problem, result.parameters, r) for r in at]
        per_power[f"{power:g}"] = {c: {"mean": fmean(e[c] for e in errors), "sd": pstdev(e[c] for e in errors)}
                                   for c in COMPONENTS}
        ends = []
        for run in at:
            target, model = _model(problem, result.parameters, run)
            ends.append(float(model[1, -1] - target[1, -1]))
        brake_end[f"{power:g}"] = {"mean": fmean(ends), "by_wheel": dict(zip((r.wheel for r in at), ends,
                                                                              strict=True))}
    five = Problem(averaged, dof=5)
    five_result = fit_lsq(five) if method == "lsq" else fit_anneal(five, seed=0)

    def shoe_max(p: Problem, params: dict) -> float:
        return max(float(np.max(np.abs(_errors_pct(*_model(p, params, d))[1]))) for d in p.wheels.values())

    trips = trip_predictions(tests + extra)
    summary = {
        "method": method, "fit_rmse_pct": result.rmse_pct,
        "averaged_rmse_pct": averaged_rmse,
        "per_power_rmse_pct": per_power,
        "brake_error_c": {p: v["mean"] for p, v in brake_end.items()},
        "brake_error_c_by_wheel": {p: v["by_wheel"] for p, v in brake_end.items()},
        "five_dof_shoe_max_error_pct": {"four_dof": shoe_max(problem, result.parameters),
                                        "five_dof": shoe_max(five, five_result.parameters)},
        "five_dof_fit_rmse_pct": five_result.rmse_pct,
        "trip_prediction_error_pct": {run: t["error_pct"] for run, t in trips.items()},
        "trips": trips,
        "trip_prediction_spread": spread,
        "fitted_parameters": {w: p.as_dict() for w, p in result.parameters.items()},
        "calibration": calibration(),
    }
    return summary, problem, result


def plot(problem: Problem, result: object, wheel: str, path: Path) -> None:
    """Model against plant for one wheel (the dissertation's Figure 6.1): temperatures above, errors below."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = problem.wheels[wheel]
    target, model = _model(problem, result.parameters, data)
    hours = data.t_s / 3600
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 7), sharex=True, height_ratios=(2, 1))
    labels = {"beam": "beam (body average)", "shoe": "shoe", "rim": "rim", "tyre": "tyre (average)"}
    for k, component in enumerate(COMPONENTS):
        line, = top.plot(hours, model[k], lw=1.6, label=f"model: {labels[component]}")
        top.plot(hours[::6], target[k][::6], "o", ms=3, color=line.get_color(), label=f"plant: {labels[component]}")
        bottom.plot(hours[1:], -_errors_pct(target, model)[k], lw=1.4, color=line.get_color(), label=component)
    bottom.axhline(0.0, color="0.5", lw=0.8)
    top.set_ylabel("temperature (°C)")
    top.set_title(f"{wheel}: the four-DoF model fitted to the physical plant's power-averaged tests "
                  f"({len(data.runs)} tests, 1–4 kW)", fontsize=10)
    top.legend(ncol=2, fontsize=8, loc="upper left")
    bottom.set_ylabel("model − plant (% of plant)")
    bottom.set_xlabel("time from brake-on (h)")
    bottom.legend(ncol=4, fontsize=8, loc="lower right")
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="the figures as JSON on stdout")
    parser.add_argument("--plot", type=Path, metavar="FILE.png", help="model against plant for --wheel")
    parser.add_argument("--wheel", default="dual-steel", choices=tested_wheels())
    parser.add_argument("--method", choices=("lsq", "anneal"), default="lsq",
                        help="the fit: scipy's least squares (default) or the dissertation's annealing, one solution")
    parser.add_argument("--step-s", type=float, default=30.0, help="the synthetic rows' spacing (s; default 30)")
    args = parser.parse_args()
    if args.plot and not args.plot.parent.is_dir():
        parser.error(f"--plot: no folder {args.plot.parent}")
    if args.plot and args.plot.exists() and args.plot.suffix != ".png":
        parser.error(f"--plot {args.plot}: not replacing a file that is not a PNG")
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="fidelity-") as scratch:
        print(f"synthesising {len(tested_wheels()) * len(POWERS_W)} + {len(derived_wheels())} tests of "
              f"{2 * PROTOCOL_H:g} h on the physical plant…", file=sys.stderr)
        tests, extra = synthesise(Path(scratch), args.step_s)
        spread = trip_spread(Path(scratch), args.step_s)
    print("fitting…", file=sys.stderr)
    summary, problem, result = evaluate(tests, extra, args.method, spread)
    if args.plot:
        plot(problem, result, args.wheel, args.plot)
    summary["machine"] = machine()
    summary["wall_s"] = time.perf_counter() - started
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"The four-DoF model ({args.method}) fitted to the physical plant's 16 power-averaged tests: "
          f"overall RMSE {summary['fit_rmse_pct']:.2f} %")
    print(f"{'RMSE % (averaged)':<18}" + "".join(f"{c:>9}" for c in (*COMPONENTS, "overall")))
    for wheel, e in summary["averaged_rmse_pct"].items():
        print(f"{wheel:<18}" + "".join(f"{e[c]:>9.2f}" for c in (*COMPONENTS, "overall")))
    print(f"\n{'each test, at its power':<24}" + "".join(f"{c:>14}" for c in COMPONENTS) + f"{'brake end °C':>15}")
    for power, e in summary["per_power_rmse_pct"].items():
        print(f"{power + ' W':<24}" + "".join(f"{e[c]['mean']:>8.2f} ±{e[c]['sd']:<4.2f}" for c in COMPONENTS)
              + f"{summary['brake_error_c'][power]:>+15.1f}")
    five = summary["five_dof_shoe_max_error_pct"]
    print(f"\nshoe's largest error on the averaged curves: four-DoF {five['four_dof']:.1f} %, five-DoF "
          f"{five['five_dof']:.1f} %")
    for run, t in summary["trips"].items():
        said = "no limit" if t["predicted_h"] is None else f"{t['predicted_limit']} at {t['predicted_h']:.2f} h"
        error = "—" if t["error_pct"] is None else f"{t['error_pct']:+.1f} %"
        print(f"trip: {run}: {t['limit']} limit crossed {t['crossed_h']:.2f} h into braking; predicted at "
              f"{t['made_at_h']:.1f} h: {said} ({error})")
    for wheel, sp in summary["trip_prediction_spread"].items():
        print(f"trip prediction on {wheel} at 4 kW: nominal plant {sp['nominal_pct']:+.1f} %; over {sp['days']} of the "
              f"lab's days ({sp['crossed']} crossed) {sp['min_pct']:+.1f} … {sp['max_pct']:+.1f} %")
    print("\ncalibration: the nominal plant against the published model, rise above ambient at the end of "
          "4 h at 2.5 kW (°C, plant/model, error %)")
    for wheel, cal in summary["calibration"].items():
        cells = "  ".join(f"{c} {r['plant_rise_c']:.1f}/{r['model_rise_c']:.1f} ({r['error_pct']:+.2f})"
                          for c, r in cal["components"].items())
        print(f"  {wheel:<18}{cells}  drum ε {cal['drum_emissivity']:.2f}")
    print(f"\n{summary['machine']}; {summary['wall_s']:.1f} s wall", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

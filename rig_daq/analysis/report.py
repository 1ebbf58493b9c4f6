"""The analysis report: summary (JSON), plots (PNG) and report.md from a fitted Problem."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from rig_daq.thermal import WheelModel, material, wheel_spec
from rig_daq.thermal.cfrp import rim_variant
from rig_daq.thermal.max_tyre import MaxTyreModel
from rig_daq.thermal.parameters import derivation, derived_wheels, unit_of
from rig_daq.timeaxis import hour_axis

from .fit import FitResult, Problem, on_bounds, run_errors, wheel_errors
from .runs import COMPONENTS

STEADY_POWER_W = 2500.0
MAX_TYRE_LOW, MAX_TYRE_HIGH = (10.0, 10.0, 1.0), (50000.0, 50000.0, 1000.0)   # τ1 (s), τ2 (s), K (W/°C)


def fit_max_tyre(t_s: np.ndarray, rise_c: np.ndarray, power_w: np.ndarray) -> dict[str, float]:
    """τ1, τ2, K of spec §5 from the A1 rise after brake-on (least squares on log-parameters)."""
    mean_power = float(np.mean(power_w))
    k0 = max(mean_power / max(float(rise_c[-1]), 0.1), 1.0)

    def residual(z: np.ndarray) -> np.ndarray:
        tau1, tau2, k = np.exp(z)
        return MaxTyreModel(tau1, tau2, k).rise_c(t_s, power_w) - rise_c

    bounds = (np.log(MAX_TYRE_LOW), np.log(MAX_TYRE_HIGH))
    best = None
    for tau2 in (100.0, 1000.0, 3000.0):   # a few starts: τ1 = τ2 and τ1 ≫ τ2 both occur (spec §5)
        z0 = np.log([3000.0, tau2, k0])
        result = least_squares(residual, np.clip(z0, bounds[0] + 1e-9, bounds[1] - 1e-9), bounds=bounds)
        if best is None or result.cost < best.cost:
            best = result
    tau1, tau2, k = sorted(np.exp(best.x[:2]), reverse=True) + [float(np.exp(best.x[2]))]
    on_bound = [name for name, v, lo, hi in zip(("tau1_s", "tau2_s", "K_w_per_c"), (tau1, tau2, k), MAX_TYRE_LOW,
                                                MAX_TYRE_HIGH, strict=True) if v <= lo * 1.001 or v >= hi * 0.999]
    return {"tau1_s": float(tau1), "tau2_s": float(tau2), "K_w_per_c": float(k),
            "rmse_c": float(np.sqrt(np.mean(best.fun ** 2))), "on_bound": on_bound}


def cfrp_what_if(problem: Problem, result: FitResult) -> dict[str, Any]:
    """spec §4.3 on the fitted wheels: CFRP variants whose references were all fitted (4-DoF)."""
    if problem.dof != 4:
        return {"note": "the CFRP what-if is built from the four-DoF fit only"}
    out: dict[str, Any] = {}
    any_params = next(iter(result.parameters.values()))
    shared = {k: getattr(any_params, k) for k in ("U_ba", "U_sb", "U_sa", "C_b", "C_s", "Q_friction",
                                                   "Q_hysteresis")}
    for name in derived_wheels():
        how = derivation(name)
        if not all(w in result.parameters for w in how["references"]):
            missing = [w for w in how["references"] if w not in result.parameters]
            out.setdefault("not_built", {})[name] = f"needs a fit of {', '.join(missing)}"
            continue
        refs = [dataclasses.replace(wheel_spec(w), fitted={k: getattr(result.parameters[w], k)
                                                           for k in ("U_sr", "U_rt", "U_ra", "U_ta")})
                for w in how["references"]]
        params = rim_variant(refs, material(how["rim_material"]), shared)
        steady = WheelModel(params, name).steady_state(STEADY_POWER_W)
        out[name] = {"parameters": params.as_dict(), "steady_state_2500w": steady["temperature_c"]}
    return out


def summarise(problem: Problem, result: FitResult, weights_searched: bool) -> dict[str, Any]:
    per_wheel = wheel_errors(problem, result.parameters)
    by_power: dict[str, dict[str, dict[str, float]]] = {}
    for w, data in problem.wheels.items():
        for run in data.runs:
            by_power.setdefault(w, {})[f"{run.requested_w:g}W"] = run_errors(problem, result.parameters, run)
    steady, flows, max_tyre = {}, {}, {}
    for w, params in result.parameters.items():
        s = WheelModel(params, w).steady_state(STEADY_POWER_W)
        steady[w] = {c: s["temperature_c"][c] for c in COMPONENTS}
        flows[w] = s["heat_flow_w"]
    for w, data in problem.wheels.items():
        max_tyre[w] = fit_max_tyre(data.t_s, data.measured["tyre_max"] - data.measured["tyre_max"][0], data.power_w)
    warnings = [f"fit: {text}" for text in on_bounds(problem, result.u)]
    warnings += [f"maximum tyre of {w}: {name} = {m[name]:.6g} is on its bound" for w, m in max_tyre.items()
                 for name in m["on_bound"]]
    return {
        "warnings": warnings,
        "skipped": list(problem.skipped),
        "method": result.method, "dof": problem.dof,
        "rmse_pct": {"overall": result.rmse_pct, **per_wheel},
        "rmse_pct_by_power": by_power,
        "parameters": {w: p.as_dict() for w, p in result.parameters.items()},
        "steady_state_2500w": steady, "heat_flow_2500w": flows,
        "weights": {"W_b": problem.weights.W_b, "W_r": problem.weights.W_r, "searched": weights_searched},
        "fit_s": result.fit_s, "evaluations": result.evaluations,
        "cfrp": cfrp_what_if(problem, result), "max_tyre": max_tyre,
        "runs": {w: [r.run_id for r in d.runs] for w, d in problem.wheels.items()},
        "plants": {r.run_id: r.plant for d in problem.wheels.values() for r in d.runs if r.plant},
        "single_wheel": problem.wheel_names[0] if problem.single_wheel else None,
        "shared": list(problem.shared),
        "stopped_by_drill": [{"run": r.run_id, "drills": r.stopped_by, "fitted_h": round(float(r.t_s[-1]) / 3600, 3)}
                             for d in problem.wheels.values() for r in d.runs if r.stopped_by],
        "braking_h": {w: round(float(d.t_s[-1]) / 3600, 3) for w, d in problem.wheels.items()},
    }


def plots(problem: Problem, result: FitResult, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"beam": "tab:blue", "shoe": "tab:red", "rim": "tab:green", "tyre": "tab:orange"}
    written = []
    for w, data in problem.wheels.items():
        target = problem.targets[w]
        model = problem.simulate(result.parameters[data.wheel], data.t_s, data.power_w, target[:, 0], data.ambient_c)
        seconds = data.t_s   # the axis says h:mm
        fig, (top, bottom) = plt.subplots(2, 1, figsize=(10, 7), dpi=100, sharex=True,
                                          gridspec_kw={"height_ratios": [3, 1.3]})
        for i, c in enumerate(COMPONENTS):
            top.plot(seconds, target[i], ".", ms=3, color=colours[c], alpha=0.5, label=f"{c} measured")
            top.plot(seconds, model[i], "-", lw=2, color=colours[c], label=f"{c} model")
            err = 100 * (target[i] - model[i]) / target[i]
            bottom.plot(seconds, err, color=colours[c], lw=1.2)
        top.set_ylabel("temperature (°C)")
        top.set_title(f"{w}: power-averaged braking ({np.mean(data.power_w):.0f} W mean), {result.method} fit")
        # below the plot: a legend inside it hid the first hour's curves
        top.legend(ncol=4, fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.04), frameon=False)
        top.grid(alpha=0.3)
        bottom.axhline(0, color="k", lw=0.8)
        bottom.set_ylabel("error (%)")
        hour_axis(bottom, float(seconds[-1] - seconds[0]))
        bottom.set_xlabel("time after brake-on (h:mm)")
        bottom.grid(alpha=0.3)
        fig.tight_layout()
        path = out / f"fit_{re.sub(r'[^A-Za-z0-9.-]+', '_', w).strip('_')}.png"
        fig.savefig(path)
        plt.close(fig)
        written.append(path)
    fig, ax = plt.subplots(figsize=(10, 5), dpi=100)
    wheels = list(result.parameters)
    paths = list(WheelModel(result.parameters[wheels[0]]).steady_state(STEADY_POWER_W)["heat_flow_w"])
    width = 0.8 / len(wheels)
    for k, w in enumerate(wheels):
        flows = WheelModel(result.parameters[w]).steady_state(STEADY_POWER_W)["heat_flow_w"]
        ax.bar(np.arange(len(paths)) + k * width, [flows.get(p, 0.0) for p in paths], width, label=w)
    ax.set_xticks(np.arange(len(paths)) + width * (len(wheels) - 1) / 2, [p.replace("_", "→") for p in paths])
    ax.set_ylabel("heat flow at steady state, 2.5 kW (W)")
    ax.set_title("heat paths of the fitted models")
    ax.legend()
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    path = out / "heat_flows.png"
    fig.savefig(path)
    plt.close(fig)
    return [*written, path]


def report_md(summary: dict[str, Any], images: list[Path]) -> str:
    lines = [f"# Thermal model fit ({summary['method']}, {summary['dof']}-DoF)", "",
             f"Overall RMSE **{summary['rmse_pct']['overall']:.3f} %**, fit in {summary['fit_s']:.2f} s; "
             f"weights W_b = {summary['weights']['W_b']:g}, W_r = {summary['weights']['W_r']:g}"
             f"{' (grid search)' if summary['weights']['searched'] else ' (given)'}.", "",
             "## RMSE per wheel and component (%)", "", "| wheel | " + " | ".join(COMPONENTS) + " |",
             "|---" * (len(COMPONENTS) + 1) + "|"]
    for w, errors in summary["rmse_pct"].items():
        if w != "overall":
            lines.append(f"| {w} | " + " | ".join(f"{errors[c]:.3f}" for c in COMPONENTS) + " |")
    if summary["warnings"]:
        lines += ["", "## Warnings", ""] + [f"- {w}" for w in summary["warnings"]]
    if summary.get("single_wheel"):
        lines += ["", f"One wheel's runs ({summary['single_wheel']}): the parameters spec §4.2 shares across "
                  f"wheels ({', '.join(summary['shared'])}) are fitted from this wheel alone.", ""]
    plants = summary.get("plants", {})
    named = lambda run: f"{run} ({plants[run]} plant)" if run in plants else run  # noqa: E731
    lines += ["", "## The runs behind each curve", "", "| curve | runs |", "|---|---|"]
    lines += [f"| {w} | {', '.join(map(named, runs))} |" for w, runs in summary["runs"].items()]
    if plants:
        lines += ["", "Simulated runs are named with the simulator's plant that made them: lumped (the model "
                  "itself: a fit recovers it) or physical (a plant that is not the model)."]
    if summary.get("stopped_by_drill"):
        lines += ["", "## Runs a drill stopped, fitted up to the stop (their data sound)", "",
                  "| run | drill | fitted (h of braking) |", "|---|---|---|"]
        lines += [f"| {s['run']} | {s['drills']} | {s['fitted_h']:g} |" for s in summary["stopped_by_drill"]]
    if summary["skipped"]:
        lines += ["", "## Runs left out", "", "| run | why |", "|---|---|"]
        lines += [f"| {s['run']} | {s['reason']} |" for s in summary["skipped"]]
    lines += ["", "## RMSE per braking power (%), each run simulated with its own power and start", "",
              "| wheel | power | " + " | ".join(COMPONENTS) + " |", "|---|---" + "|---" * len(COMPONENTS) + "|"]
    for w, powers in summary["rmse_pct_by_power"].items():
        for power, errors in powers.items():
            lines.append(f"| {w} | {power} | " + " | ".join(f"{errors[c]:.3f}" for c in COMPONENTS) + " |")
    lines += ["", "## Fitted parameters", ""]
    keys = list(next(iter(summary["parameters"].values())))
    lines += ["| parameter | unit | " + " | ".join(summary["parameters"]) + " |",
              "|---|---" + "|---" * len(summary["parameters"]) + "|"]
    for k in keys:
        lines.append(f"| {k} | {unit_of(k)} | " + " | ".join(f"{p[k]:.5g}" for p in summary["parameters"].values())
                     + " |")
    lines += ["", "## Steady state at 2.5 kW (°C)", "", "| wheel | " + " | ".join(COMPONENTS) + " |",
              "|---" * (len(COMPONENTS) + 1) + "|"]
    for w, s in summary["steady_state_2500w"].items():
        lines.append(f"| {w} | " + " | ".join(f"{s[c]:.1f}" for c in COMPONENTS) + " |")
    lines += ["", "## CFRP what-if (spec §4.3, from this fit), steady state at 2.5 kW (°C)", ""]
    cfrp = summary["cfrp"]
    if "note" in cfrp:
        lines.append(f"Not built: {cfrp['note']}.")
    for name, data in cfrp.items():
        if name not in ("note", "not_built"):
            s = data["steady_state_2500w"]
            lines.append(f"- {name}: " + ", ".join(f"{c} {s[c]:.1f}" for c in COMPONENTS))
    lines += [f"- {name}: not built, {why}" for name, why in cfrp.get("not_built", {}).items()]
    lines += ["", "## Maximum tyre temperature (A1), second-order fit", "",
              "| wheel | τ1 (s) | τ2 (s) | K (W/°C) | RMSE (°C) |", "|---|---|---|---|---|"]
    for w, m in summary["max_tyre"].items():
        lines.append(f"| {w} | {m['tau1_s']:.0f} | {m['tau2_s']:.0f} | {m['K_w_per_c']:.2f} | {m['rmse_c']:.3f} |")
    campaign = summary.get("campaign")
    if campaign:
        lines += ["", f"## Annealing campaign: {len(campaign['solutions'])} solutions", "",
                  f"Best: seed {campaign['best']['seed']}, RMSE {campaign['best']['rmse_pct']:.3f} %; mean solution "
                  f"(parameters averaged): RMSE {campaign['mean']['rmse_pct']:.3f} %; RMSE over the solutions "
                  f"{campaign['rmse_pct']['mean']:.3f} ± {campaign['rmse_pct']['std']:.3f} %.", "",
                  "| seed | RMSE % |", "|---|---|"]
        lines += [f"| {s['seed']} | {s['rmse_pct']:.3f} |" for s in campaign["solutions"]]
        lines += ["", "| parameter | min | mean | max | std | bounds |", "|---|---|---|---|---|---|"]
        lines += [f"| {n} | {v['min']:.4g} | {v['mean']:.4g} | {v['max']:.4g} | {v['std']:.3g} | "
                  f"{v['bounds'][0]:g}–{v['bounds'][1]:g} |" for n, v in campaign["spread"].items()]
    lines += ["", "## Plots", ""] + [f"![{p.stem}]({p.name})" for p in images]
    return "\n".join(lines) + "\n"


def campaign_plot(summary: dict[str, Any], solutions_u: list, names: list[str], out: Path) -> Path:
    """Each parameter's spread over the solutions, as its position within its bounds (0–1)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    u = np.asarray(solutions_u)
    fig, ax = plt.subplots(figsize=(10, 0.28 * len(names) + 1.5), dpi=100)
    for k in range(len(names)):
        ax.scatter(u[:, k], np.full(len(u), k), s=12, alpha=0.6, color="tab:blue")
    best = int(np.argmin([s["rmse_pct"] for s in summary["campaign"]["solutions"]]))
    ax.scatter(u[best], range(len(names)), marker="|", s=120, color="tab:red", label="best solution")
    ax.set_yticks(range(len(names)), names, fontsize=7)
    ax.set_xlim(-0.02, 1.02)
    ax.set_xlabel("position within the parameter's bounds (0 = lower, 1 = upper)")
    ax.set_title(f"{len(u)} annealing solutions: spread of each parameter")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    path = out / "campaign_spread.png"
    fig.savefig(path)
    plt.close(fig)
    return path


def write_report(out: Path, summary: dict[str, Any], problem: Problem, result: FitResult,
                 campaign: list[FitResult] | None = None) -> None:
    out.mkdir(parents=True, exist_ok=True)
    images = plots(problem, result, out)
    if campaign:
        images.append(campaign_plot(summary, [r.u for r in campaign], problem.names, out))
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "report.md").write_text(report_md(summary, images))

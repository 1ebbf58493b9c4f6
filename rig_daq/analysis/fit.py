"""The joint fit of spec §4.2: shared axle and brake parameters, per-wheel rim and tyre paths (one
wheel's runs alone: every parameter that wheel's own).

Minimises the overall percentage RMSE, e = 100·(T_exp − T_mod)/T_exp over every component of
every wheel on the 30 s grid, within the published bounds. Parameters are searched in [0, 1]
(scaled to their bounds). `lsq` is scipy's bounded least squares; `anneal` is the dissertation's
simulated annealing, seeded.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import least_squares

from rig_daq.thermal import DEFAULT_AMBIENT_C, ThermalParameters, WheelModel, wheel_parameters
from rig_daq.thermal.parameters import fit_bounds, spec_weights

from .runs import COMPONENTS, BrakingRun, WheelData

ANNEAL_BLOCK = 8192   # moves whose random numbers are drawn at once (64 kB each)
SHARED_4 = ("U_ba", "U_sb", "U_sa", "C_s", "Q_friction", "Q_hysteresis")
PER_WHEEL_4 = ("U_sr", "U_rt", "U_ra", "U_ta")
SHARED_5 = ("U_ba", "U_sb", "U_sa", "C_s", "Q_friction", "Q_hysteresis", "U_vs", "C_v")
PER_WHEEL_5 = ("U_vr", "U_rt", "U_ra", "U_ta")


@dataclass(frozen=True)
class Weights:
    W_b: float
    W_r: float
    reference_c: float = DEFAULT_AMBIENT_C

    def averages(self, measured: dict[str, np.ndarray]) -> np.ndarray:
        """(4, n) body averages from the measured values: beam and rim corrected (spec §4)."""
        ref = self.reference_c
        return np.vstack([self.W_b * measured["beam"] + (1 - self.W_b) * ref, measured["shoe"],
                          self.W_r * measured["rim"] + (1 - self.W_r) * ref, measured["tyre"]])


def default_weights() -> Weights:
    w = spec_weights()
    return Weights(w["W_b"], w["W_r"], w["reference_c"])


class Problem:
    """The fit's unknowns and its residuals for a set of power-averaged wheels."""

    def __init__(self, wheels: dict[str, WheelData], dof: int = 4, weights: Weights | None = None,
                 skipped: tuple[dict[str, str], ...] = ()) -> None:
        """``wheels``: the power-averaged curves (runs.power_average), several per wheel when its runs
        differ in length; the parameters are per wheel. ``skipped``: the runs left out, and why."""
        self.wheel_names = list(dict.fromkeys(d.wheel for d in wheels.values()))
        if not self.wheel_names:
            raise ValueError("a fit needs the runs of at least one wheel, got none")
        self.wheels, self.dof, self.skipped = wheels, dof, tuple(skipped)
        self.weights = weights or default_weights()
        self.shared, self.per_wheel = (SHARED_4, PER_WHEEL_4) if dof == 4 else (SHARED_5, PER_WHEEL_5)
        bounds = fit_bounds()
        if dof == 5:
            bounds["C_s"] = bounds["C_s_five_dof"]
        self.names = [*self.shared, *(f"{w}:{k}" for w in self.wheel_names for k in self.per_wheel)]
        self.low = np.array([bounds[n.split(":")[-1]][0] for n in self.names])
        self.high = np.array([bounds[n.split(":")[-1]][1] for n in self.names])
        self.base = {w: wheel_parameters(w, dof=dof) for w in self.wheel_names}   # C_b, C_r, C_t stay as derived
        self.targets = {w: self.weights.averages(d.measured) for w, d in wheels.items()}

    @property
    def single_wheel(self) -> bool:
        """One wheel's runs: the "shared" parameters are that wheel's, not shared across wheels."""
        return len(self.wheel_names) == 1

    def unscale(self, u: np.ndarray) -> np.ndarray:
        return self.low + np.clip(u, 0.0, 1.0) * (self.high - self.low)

    def scale(self, x: np.ndarray) -> np.ndarray:
        return (x - self.low) / (self.high - self.low)

    def parameters(self, u: np.ndarray) -> dict[str, ThermalParameters]:
        x = dict(zip(self.names, self.unscale(u), strict=True))
        shared = {k: x[k] for k in self.shared}
        out = {}
        for w in self.wheel_names:
            own = {k: x[f"{w}:{k}"] for k in self.per_wheel}
            if self.dof == 5:
                own["U_va"] = 0.0
            out[w] = replace(self.base[w], **shared, **own)
        return out

    def simulate(self, params: ThermalParameters, t: np.ndarray, power: np.ndarray, initial: np.ndarray,
                 ambient: float) -> np.ndarray:
        """(4, n) model temperatures beam, shoe, rim, tyre (the virtual node left out)."""
        model = WheelModel(params)
        if self.dof == 5:
            initial = np.insert(initial, 2, initial[1])   # friction surface starts at the shoe's
        T = model.simulate_array(t, power, initial_c=initial, ambient_c=ambient)
        return T[:, [model.states.index(c) for c in COMPONENTS]].T

    def residuals(self, u: np.ndarray) -> np.ndarray:
        out, params = [], self.parameters(u)
        for key, data in self.wheels.items():
            target = self.targets[key]
            model = self.simulate(params[data.wheel], data.t_s, data.power_w, target[:, 0], data.ambient_c)
            out.append((100.0 * (target[:, 1:] - model[:, 1:]) / target[:, 1:]).ravel())
        return np.concatenate(out)

    def rmse(self, u: np.ndarray) -> float:
        r = self.residuals(u)
        return float(math.sqrt(np.mean(r * r)))


@dataclass
class FitResult:
    method: str
    parameters: dict[str, ThermalParameters]
    rmse_pct: float
    fit_s: float
    evaluations: int
    u: np.ndarray
    solutions: list[float] = field(default_factory=list)   # every annealing solution's RMSE


def fit_lsq(problem: Problem, start: np.ndarray | None = None) -> FitResult:
    t0 = time.perf_counter()
    u0 = np.full(len(problem.names), 0.5) if start is None else start
    result = least_squares(problem.residuals, u0, bounds=(0.0, 1.0), x_scale="jac", method="trf",
                           xtol=1e-10, ftol=1e-10, max_nfev=200 * len(u0))
    return FitResult("lsq", problem.parameters(result.x), problem.rmse(result.x), time.perf_counter() - t0,
                     int(result.nfev), result.x)


def fit_anneal(problem: Problem, seed: int = 0, t0_sim: float = 1000.0, t_min: float = 1e-9,
               decay: float = 5e-4, step: float = 0.1, restarts: int = 1) -> FitResult:
    """The best of ``restarts`` independent annealing solutions, seeds seed, seed+1, … (the
    dissertation ran 100 and averaged them); each is `anneal_once`."""
    results = [anneal_once(problem, seed + k, t0_sim, t_min, decay, step) for k in range(restarts)]
    best = min(results, key=lambda r: r.rmse_pct)
    best.fit_s = sum(r.fit_s for r in results)
    best.evaluations = sum(r.evaluations for r in results)
    best.solutions = [r.rmse_pct for r in results]
    return best


def anneal_once(problem: Problem, seed: int = 0, t0_sim: float = 1000.0, t_min: float = 1e-9,
                decay: float = 5e-4, step: float = 0.1, fast: bool = True) -> FitResult:
    """spec §4.2: random start; perturb one randomly chosen parameter; accept a worse cost when
    exp(−ΔRMSE/T) ≥ R, R uniform in [0, 1); T = T0·exp(−d·i) until T ≤ Tmin (≈ 55,000 iterations
    with the published T0, Tmin and d).

    spec §4.2 does not give the perturbation's size: here a normal step in the parameter's [0, 1]
    range, each parameter's own width adapted from its own acceptance rate (Corana et al., 1987),
    so that sensitive parameters take small steps and insensitive ones large steps.

    ``fast``: the moves compiled (fastcost.anneal_moves, one wheel re-evaluated per move); False
    runs them here and evaluates `Problem.rmse` whole every time (the reference the tests compare
    with). Both draw each block's moves' numbers the same way, so a seed gives one answer.
    """
    start = time.perf_counter()
    rng = np.random.default_rng(seed)
    u = rng.uniform(0.0, 1.0, len(problem.names))
    evaluator = None
    if fast:   # imported here, not at the top: numba is ~1 s of import that a least-squares fit has no use for
        from .fastcost import FastCost

        evaluator = FastCost(problem)
    cost = evaluator.rmse(u) if evaluator is not None else problem.rmse(u)
    best_u, best = u.copy(), cost
    n = len(u)
    width, tried, accepted = np.full(n, step), np.zeros(n), np.zeros(n)
    iterations = int(math.ceil(math.log(t0_sim / t_min) / decay))
    for first in range(0, iterations, ANNEAL_BLOCK):   # the moves' numbers drawn a block at a time
        size = min(ANNEAL_BLOCK, iterations - first)
        ks, normals, uniforms = rng.integers(n, size=size), rng.standard_normal(size), rng.random(size)
        if evaluator is not None:
            costs = np.array([cost, best])   # u, best_u, width, tried, accepted and costs change in place
            cost = evaluator.anneal((u, evaluator.sse, best_u, width, tried, accepted, costs), first, ks, normals,
                                    uniforms, t0_sim, decay)
            best = float(costs[1])
            continue
        for m in range(size):   # the reference: the same moves, the whole cost each time (Problem.rmse)
            i = first + m
            temperature = t0_sim * math.exp(-decay * i)
            k = int(ks[m])
            trial = u.copy()
            trial[k] = min(1.0, max(0.0, trial[k] + normals[m] * width[k]))
            trial_cost = problem.rmse(trial)
            tried[k] += 1
            if trial_cost <= cost or math.exp(-(trial_cost - cost) / temperature) >= uniforms[m]:
                u, cost = trial, trial_cost
                accepted[k] += 1
                if cost < best:
                    best_u, best = u.copy(), cost
            if i % (20 * n) == 20 * n - 1:
                rate = accepted / np.maximum(tried, 1)
                width = np.clip(width * np.where(rate > 0.4, 1.25, np.where(rate < 0.2, 0.8, 1.0)), 1e-5, 0.5)
                tried[:], accepted[:] = 0, 0
    return FitResult("anneal", problem.parameters(best_u), best, time.perf_counter() - start, iterations + 1, best_u)


def run_errors(problem: Problem, params: dict[str, ThermalParameters], run: BrakingRun) -> dict[str, float]:
    """Percentage RMSE per component of one run, simulated with its own power and start."""
    target = problem.weights.averages(run.measured)
    model = problem.simulate(params[run.wheel], run.t_s, run.power_w, target[:, 0], run.ambient_c)
    e = 100.0 * (target[:, 1:] - model[:, 1:]) / target[:, 1:]
    return {c: float(np.sqrt(np.mean(e[i] ** 2))) for i, c in enumerate(COMPONENTS)}


def wheel_errors(problem: Problem, params: dict[str, ThermalParameters]) -> dict[str, dict[str, float]]:
    out = {}
    for w, data in problem.wheels.items():
        target = problem.targets[w]
        model = problem.simulate(params[data.wheel], data.t_s, data.power_w, target[:, 0], data.ambient_c)
        e = 100.0 * (target[:, 1:] - model[:, 1:]) / target[:, 1:]
        out[w] = {c: float(np.sqrt(np.mean(e[i] ** 2))) for i, c in enumerate(COMPONENTS)}
    return out


def on_bounds(problem: Problem, u: np.ndarray, tolerance: float = 1e-3) -> list[str]:
    """The fitted parameters that ended on a bound of their range (the fit wanted beyond it)."""
    return [f"{name} = {x:.6g} is on its {'lower' if v < 0.5 else 'upper'} bound"
            for name, v, x in zip(problem.names, np.clip(u, 0, 1), problem.unscale(u), strict=True)
            if v <= tolerance or v >= 1 - tolerance]

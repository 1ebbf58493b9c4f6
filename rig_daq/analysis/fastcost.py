"""The joint fit's cost, fast: what simulated annealing evaluates ~55,000 times a solution.

`Problem.rmse` (fit.py) stays the plain statement of the cost and the tests' oracle. Here each
wheel's model is built and run in one compiled function (numba): the 4×4 (5×5) network's
symmetric eigendecomposition gives its exact one-step matrix for the 30 s grid, and the recursion
over the run's points accumulates the squared percentage errors. Built with numpy objects, one
wheel's evaluation costs ~0.2 ms of Python and object overhead; compiled it costs a few µs, so
numba earns its keep here (a 10–20× faster solution), and only here. Annealing moves one
parameter at a time, so only the wheel it belongs to (or all, for a shared one) is re-evaluated.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable

from . import compiled  # before numba: where the compiled cost is kept  # isort: skip

import numba  # noqa: E402
import numpy as np  # noqa: E402

from .runs import COMPONENTS  # noqa: E402

# Slots of the per-wheel parameter vector given to the compiled model, by degrees of freedom.
SLOTS = {4: ("U_ba", "U_sb", "U_sa", "C_s", "Q_friction", "Q_hysteresis", "U_sr", "U_rt", "U_ra", "U_ta",
             "C_b", "C_r", "C_t"),
         5: ("U_ba", "U_sb", "U_sa", "C_s", "Q_friction", "Q_hysteresis", "U_vs", "C_v", "U_vr", "U_rt", "U_ra",
             "U_ta", "C_b", "C_r", "C_t")}


@numba.njit(cache=True)
def _link(A: np.ndarray, i: int, j: int, u: float) -> None:
    A[i, i] += u
    A[j, j] += u
    A[i, j] -= u
    A[j, i] -= u


@numba.njit(cache=True)
def _network(pw: np.ndarray, dof: int) -> tuple:
    """A (conductances), capacities, constant heat, air conductances, braking node, output rows."""
    n = dof
    A = np.zeros((n, n))
    cap, heat, air = np.zeros(n), np.zeros(n), np.zeros(n)
    if dof == 4:   # beam, shoe, rim, tyre
        _link(A, 1, 0, pw[1])
        _link(A, 1, 2, pw[6])
        _link(A, 2, 3, pw[7])
        air[0], air[1], air[2], air[3] = pw[0], pw[2], pw[8], pw[9]
        cap[0], cap[1], cap[2], cap[3] = pw[10], pw[3], pw[11], pw[12]
        heat[0], heat[3] = pw[4], pw[5]
        brake, out = 1, np.array([0, 1, 2, 3])
    else:          # beam, shoe, virtual, rim, tyre; U_va = 0
        _link(A, 1, 0, pw[1])
        _link(A, 2, 1, pw[6])
        _link(A, 2, 3, pw[8])
        _link(A, 3, 4, pw[9])
        air[0], air[1], air[3], air[4] = pw[0], pw[2], pw[10], pw[11]
        cap[0], cap[1], cap[2], cap[3], cap[4] = pw[12], pw[3], pw[7], pw[13], pw[14]
        heat[0], heat[4] = pw[4], pw[5]
        brake, out = 2, np.array([0, 1, 3, 4])
    for i in range(n):
        A[i, i] += air[i]
    return A, cap, heat, air, brake, out


@numba.njit(cache=True)
def wheel_sse(pw: np.ndarray, dof: int, ambient_c: float, h_s: float, power_w: np.ndarray,
              target: np.ndarray) -> float:
    """Σ over the run's points after the first of (100·(measured − model)/measured)² for the four
    components, the model started at the first measured point (the virtual node at the shoe's)."""
    A, cap, heat, air, brake, out = _network(pw, dof)
    n = dof
    root = np.sqrt(cap)
    M = A / np.outer(root, root)
    lam, V = np.linalg.eigh(M)
    P = V / root.reshape(n, 1)
    Pinv = V.T * root.reshape(1, n)
    G = V.T / root.reshape(1, n)
    Ad = P @ np.diag(np.exp(-lam * h_s)) @ Pinv
    s0 = P @ ((G @ (air * ambient_c + heat)) / lam)        # steady state without braking
    s1 = P @ (G[:, brake] / lam)                            # its rise per watt of braking
    step = np.eye(n) - Ad
    c0, c1 = step @ s0, step @ s1
    T = np.empty(n)
    for i in range(4):
        T[out[i]] = target[i, 0]
    if dof == 5:
        T[2] = target[1, 0]
    sse = 0.0
    nxt = np.empty(n)
    for k in range(power_w.size - 1):
        p = power_w[k]
        for i in range(n):
            acc = c0[i] + c1[i] * p
            for j in range(n):
                acc += Ad[i, j] * T[j]
            nxt[i] = acc
        T[:] = nxt
        for i in range(4):
            measured = target[i, k + 1]
            e = 100.0 * (measured - T[out[i]]) / measured
            sse += e * e
    return sse


@numba.njit(cache=True)
def curves_sse(u: np.ndarray, low: np.ndarray, high: np.ndarray, curves: np.ndarray, index: np.ndarray,
               const: np.ndarray, dof: int, ambient: np.ndarray, h: np.ndarray, power: np.ndarray,
               target: np.ndarray, offsets: np.ndarray, sse: np.ndarray) -> np.ndarray:
    """``sse`` with the curves listed in ``curves`` evaluated anew at ``u`` (the fit's [0, 1]
    coordinates, unscaled here): one compiled call a move, so that what a move costs in Python is
    one call, not one a curve (the per-curve calls and numpy's small-array work had made a solution
    1.4× slower once the fit went over curves of their own length). The curves' data are laid end
    to end: curve c's points are ``offsets[c]:offsets[c + 1]``."""
    out = sse.copy()
    slots = index.shape[1]
    pw = np.empty(slots)
    for c in curves:
        for s in range(slots):
            i = index[c, s]
            if i >= 0:
                v = min(1.0, max(0.0, u[i]))
                pw[s] = low[i] + v * (high[i] - low[i])
            else:
                pw[s] = const[c, s]
        a, b = offsets[c], offsets[c + 1]
        out[c] = wheel_sse(pw, dof, ambient[c], h[c], power[a:b], target[:, a:b])
    return out


@numba.njit(cache=True)
def anneal_moves(state: tuple, first: int, ks: np.ndarray, normals: np.ndarray, uniforms: np.ndarray,
                 t0_sim: float, decay: float, touches: np.ndarray, touched: np.ndarray, count: int,
                 low: np.ndarray, high: np.ndarray, index: np.ndarray, const: np.ndarray, dof: int,
                 ambient: np.ndarray, h: np.ndarray, power: np.ndarray, target: np.ndarray,
                 offsets: np.ndarray) -> float:
    """Moves ``first``, ``first`` + 1, … of `fit.anneal_once` on ``state`` (u, sse, best_u, width,
    tried, accepted, costs: [cost, best]), in place: the same loop, compiled, on the same drawn
    numbers (move i: parameter ks[i], step normals[i]·width, acceptance uniforms[i]). Parameter k's
    curves are touched[touches[k]:touches[k + 1]]. Returns the cost."""
    u, sse, best_u, width, tried, accepted, costs = state
    n = u.size
    cost, best = costs[0], costs[1]
    trial = u.copy()
    for m in range(ks.size):
        i = first + m
        temperature = t0_sim * math.exp(-decay * i)
        k = ks[m]
        trial[:] = u
        trial[k] = min(1.0, max(0.0, trial[k] + normals[m] * width[k]))
        parts = curves_sse(trial, low, high, touched[touches[k]:touches[k + 1]], index, const, dof, ambient, h,
                           power, target, offsets, sse)
        trial_cost = math.sqrt(parts.sum() / count)
        tried[k] += 1
        if trial_cost <= cost or math.exp(-(trial_cost - cost) / temperature) >= uniforms[m]:
            u[:] = trial
            cost = trial_cost
            sse[:] = parts
            accepted[k] += 1
            if cost < best:
                best_u[:] = u
                best = cost
        if i % (20 * n) == 20 * n - 1:
            for j in range(n):
                rate = accepted[j] / max(tried[j], 1.0)
                grow = 1.25 if rate > 0.4 else (0.8 if rate < 0.2 else 1.0)
                width[j] = min(0.5, max(1e-5, width[j] * grow))
                tried[j], accepted[j] = 0.0, 0.0
    costs[0], costs[1] = cost, best
    return cost


_ready = False


def warm_up_arguments(dof: int) -> tuple:
    """wheel_sse's arguments for a three-point run: what `ready` compiles it on (target is
    components × points; compiled code reads outside a smaller array without a word)."""
    return np.ones(len(SLOTS[dof])), dof, 20.0, 30.0, np.zeros(3), np.full((4, 3), 20.0)


def _on_stderr(line: str) -> None:
    print(line, file=sys.stderr)


def ready(say: Callable[[str], None] | None = _on_stderr) -> float:
    """Compile (or load from compiled.CACHE_DIR) the cost, once a process; says "compiling the
    fit, once: … s" (on stderr unless ``say`` is given, or None for nothing) when it had to compile.
    Returns the seconds it took."""
    global _ready
    if _ready:
        return 0.0
    started = time.perf_counter()
    for dof in SLOTS:
        wheel_sse(*warm_up_arguments(dof))
        pw, _, ambient, h, power, target = warm_up_arguments(dof)
        n = pw.size
        curves_sse(np.full(n, 0.5), np.zeros(n), pw, np.zeros(1, np.int64), np.arange(n).reshape(1, n),
                   np.zeros((1, n)), dof, np.full(1, ambient), np.full(1, h), power, target,
                   np.array([0, power.size]), np.zeros(1))
        state = (np.full(n, 0.5), np.zeros(1), np.full(n, 0.5), np.full(n, 0.1), np.zeros(n), np.zeros(n),
                 np.ones(2))   # every parameter moves the one curve
        anneal_moves(state, 0, np.zeros(2, np.int64), np.zeros(2), np.zeros(2), 1.0, 1e-2, np.arange(n + 1),
                     np.zeros(n, np.int64), 4 * (power.size - 1), np.zeros(n), pw, np.arange(n).reshape(1, n),
                     np.zeros((1, n)), dof, np.full(1, ambient), np.full(1, h), power, target,
                     np.array([0, power.size]))
    took = time.perf_counter() - started
    _ready = True
    misses = sum(sum(f.stats.cache_misses.values()) for f in (wheel_sse, curves_sse, anneal_moves))
    if misses and say is not None:
        say(f"compiling the fit, once: {took:.1f} s (kept in {compiled.CACHE_DIR} for the next ones)")
    return took


class FastCost:
    """`Problem.rmse`, evaluated per wheel and remembered, for moves of one parameter at a time."""

    def __init__(self, problem) -> None:  # noqa: ANN001 (fit.Problem; imported there)
        ready()
        self.problem = problem
        self.dof = problem.dof
        slots = SLOTS[self.dof]
        self.wheels = list(problem.wheels)
        self._index, self._const, self._data = [], [], []
        position = {name: k for k, name in enumerate(problem.names)}
        for key in self.wheels:   # the curves: several of one wheel when its runs differ in length
            w = problem.wheels[key].wheel
            base = problem.base[w]
            index = np.array([position.get(s, position.get(f"{w}:{s}", -1)) for s in slots])
            const = np.array([0.0 if i >= 0 else float(getattr(base, s)) for s, i in zip(slots, index, strict=True)])
            data, target = problem.wheels[key], problem.targets[key]
            h = np.diff(data.t_s)
            if h.size == 0 or h.max() - h.min() > 1e-9 * h[0]:
                raise ValueError(f"{w}: the fast cost needs a uniform time grid")
            self._index.append(index)
            self._const.append(const)
            self._data.append((float(data.ambient_c), float(h[0]), np.ascontiguousarray(data.power_w, dtype=float),
                               np.ascontiguousarray(target, dtype=float)))
        self.count = sum(len(COMPONENTS) * (d[2].size - 1) for d in self._data)
        shared, per = len(problem.shared), len(problem.per_wheel)
        # which curves a move of parameter k touches: all for a shared one, else its wheel's
        of_wheel = [problem.wheels[key].wheel for key in self.wheels]
        self.touches = [list(range(len(self.wheels))) if k < shared else
                        [c for c, w in enumerate(of_wheel) if w == problem.wheel_names[(k - shared) // per]]
                        for k in range(len(problem.names))]
        self.sse = np.zeros(len(self.wheels))
        # the same, laid out for curves_sse
        self._low, self._high = problem.low.astype(float), problem.high.astype(float)
        self._index_all = np.ascontiguousarray(np.vstack(self._index), dtype=np.int64)
        self._const_all = np.ascontiguousarray(np.vstack(self._const), dtype=float)
        self._ambient = np.array([d[0] for d in self._data])
        self._h = np.array([d[1] for d in self._data])
        self._power = np.ascontiguousarray(np.concatenate([d[2] for d in self._data]))
        self._target = np.ascontiguousarray(np.hstack([d[3] for d in self._data]))
        self._offsets = np.cumsum([0] + [d[2].size for d in self._data]).astype(np.int64)
        self._every = np.arange(len(self.wheels), dtype=np.int64)
        # ``touches`` laid end to end for the compiled code: parameter k's curves are touched[at[k]:at[k + 1]]
        self._touched = np.array([c for curves in self.touches for c in curves], dtype=np.int64)
        self._touch_at = np.cumsum([0] + [len(curves) for curves in self.touches]).astype(np.int64)

    def _sse(self, u: np.ndarray, curves: np.ndarray) -> np.ndarray:
        return curves_sse(u, self._low, self._high, curves, self._index_all, self._const_all, self.dof,
                          self._ambient, self._h, self._power, self._target, self._offsets, self.sse)

    def rmse(self, u: np.ndarray) -> float:
        """The cost of ``u`` from scratch; remembers each wheel's part."""
        self.sse = self._sse(u, self._every)
        return math.sqrt(self.sse.sum() / self.count)

    def anneal(self, state: tuple, first: int, ks: np.ndarray, normals: np.ndarray, uniforms: np.ndarray,
               t0_sim: float, decay: float) -> float:
        """`anneal_moves` on this problem's curves (``state``: see there); returns the cost."""
        return anneal_moves(state, first, ks, normals, uniforms, t0_sim, decay, self._touch_at, self._touched,
                            self.count, self._low, self._high, self._index_all, self._const_all, self.dof,
                            self._ambient, self._h, self._power, self._target, self._offsets)

    def trial(self, u: np.ndarray, k: int) -> tuple[float, np.ndarray]:
        """The cost of ``u`` (differing from the remembered one in parameter k) and its wheel parts."""
        sse = self._sse(u, self._touched[self._touch_at[k]:self._touch_at[k + 1]])
        return math.sqrt(sse.sum() / self.count), sse


if __name__ == "__main__":
    # compile ahead: `python -m rig_daq.analysis.fastcost`, on the module's own copy (not __main__'s),
    # so that numba caches it under the module's name
    from rig_daq.analysis import fastcost

    fastcost.ready()

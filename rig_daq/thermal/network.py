"""A linear lumped thermal network B·dT/dt + A·T = C(t), stepped exactly.

A is symmetric and B diagonal, so B^-1/2·A·B^-1/2 has a real orthonormal eigenbasis: in its
modal coordinates every mode relaxes on its own towards its steady value, and a step of any
length with inputs held constant is exact (the matrix exponential, one exp per mode).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from .parameters import DEFAULT_AMBIENT_C
from .recurrence import first_order

if TYPE_CHECKING:
    import pandas as pd


@dataclass(frozen=True)
class Link:
    """A heat path between two bodies; positive flow is from ``hot`` to ``cold``."""

    hot: str
    cold: str
    U: float


def as_time_grid(t_s: object) -> np.ndarray:
    """A 1-D, finite, strictly increasing time grid in seconds, or ValueError."""
    return _grid(t_s)[0]


def _grid(t_s: object) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t_s, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"time grid must be a non-empty 1-D array of seconds, got shape {t.shape}")
    if not np.isfinite(t).all():
        raise ValueError("time grid contains NaN or infinite values")
    h = np.diff(t)
    if h.size and h.min() <= 0:
        k = int(np.argmax(h <= 0))
        raise ValueError(f"time grid must be strictly increasing: t[{k}]={t[k]} then t[{k + 1}]={t[k + 1]}")
    return t, h


def as_power_profile(power_w: object, n: int, name: str = "braking power") -> np.ndarray:
    """A scalar or n values of non-negative power in W, held over each interval."""
    p = np.asarray(power_w, dtype=float)
    if p.ndim == 0:
        p = np.full(n, float(p))
    if p.shape != (n,):
        raise ValueError(f"{name} must be a scalar or one value per time point ({n}), got shape {p.shape}")
    if not np.isfinite(p).all():
        raise ValueError(f"{name} contains NaN or infinite values")
    if p.min() < 0:
        raise ValueError(f"{name} must be >= 0 W, got {p.min():g} W")
    return p


class ThermalNetwork:
    """Bodies with capacities, heat paths between them and to ambient air, and heat sources.

    One input, the braking power, enters ``braking_node``; ``heat_w`` are constant sources.
    """

    def __init__(
        self,
        capacity_j_per_c: Mapping[str, float],
        links: Sequence[Link],
        air_w_per_c: Mapping[str, float],
        heat_w: Mapping[str, float],
        braking_node: str,
    ) -> None:
        self.states = tuple(capacity_j_per_c)
        index = {s: i for i, s in enumerate(self.states)}
        n = len(self.states)
        self.links = tuple(links)
        self.air_w_per_c = np.array([air_w_per_c.get(s, 0.0) for s in self.states])
        self.heat_w = np.array([heat_w.get(s, 0.0) for s in self.states])
        self.capacity = np.array([capacity_j_per_c[s] for s in self.states], dtype=float)
        if np.any(self.capacity <= 0):
            raise ValueError("every thermal capacity must be > 0 J/°C")
        A = np.diag(self.air_w_per_c.astype(float))
        for link in self.links:
            i, j = index[link.hot], index[link.cold]
            A[i, i] += link.U
            A[j, j] += link.U
            A[i, j] -= link.U
            A[j, i] -= link.U
        self.A = A
        self.B = np.diag(self.capacity)
        self.braking_input = np.zeros(n)
        self.braking_input[index[braking_node]] = 1.0
        self._index = index
        # Modal form: T = P z, z = Pinv T, dz/dt = -λ z + G C.
        root = np.sqrt(self.capacity)
        lam, V = np.linalg.eigh(A / np.outer(root, root))
        if np.any(lam <= 0):
            raise ValueError("the network has no path to ambient: no steady state exists")
        self.rates_per_s = lam
        self._P = V / root[:, None]
        self._Pinv = V.T * root[None, :]
        self._G = V.T / root[None, :]
        self._target_heat = self._G @ self.heat_w / lam
        self._target_per_ambient_c = self._G @ self.air_w_per_c / lam
        self._target_per_watt = self._G @ self.braking_input / lam

    @cached_property
    def _column_index(self) -> pd.Index:
        """Built once: a list costs pandas 20 µs a call."""
        import pandas as pd

        return pd.Index(self.columns)

    @property
    def columns(self) -> tuple[str, ...]:
        return tuple(f"{s}_c" for s in self.states)

    @property
    def time_constants_s(self) -> np.ndarray:
        """Modal time constants, slowest first."""
        return np.sort(1.0 / self.rates_per_s)[::-1]

    def load_vector(self, braking_power_w: float, ambient_c: float = DEFAULT_AMBIENT_C) -> np.ndarray:
        """C: heat into each body with every body at 0 °C (W)."""
        return self.air_w_per_c * ambient_c + self.heat_w + self.braking_input * braking_power_w

    def _modal_target(self, braking_power_w: np.ndarray | float, ambient_c: float) -> np.ndarray:
        """Modal steady state for each braking power (one row per value of an array)."""
        const = self._target_heat + ambient_c * self._target_per_ambient_c
        return const + np.multiply.outer(braking_power_w, self._target_per_watt)

    def steady_temperatures(self, braking_power_w: float, ambient_c: float = DEFAULT_AMBIENT_C) -> np.ndarray:
        return np.linalg.solve(self.A, self.load_vector(braking_power_w, ambient_c))

    def heat_flows_w(self, temperatures_c: np.ndarray, ambient_c: float = DEFAULT_AMBIENT_C) -> dict[str, float]:
        """Flow on every path, hot→cold (W), named ``hot_cold`` and ``body_air``."""
        T = np.asarray(temperatures_c, dtype=float)
        flows = {f"{k.hot}_{k.cold}": k.U * (T[self._index[k.hot]] - T[self._index[k.cold]]) for k in self.links}
        for s, u in zip(self.states, self.air_w_per_c, strict=True):
            if u:
                flows[f"{s}_air"] = u * (T[self._index[s]] - ambient_c)
        return {k: float(v) for k, v in flows.items()}

    def steady_state(self, braking_power_w: float, ambient_c: float = DEFAULT_AMBIENT_C) -> dict[str, dict[str, float]]:
        """Steady temperatures (°C) and heat flows (W) at a constant braking power."""
        as_power_profile(braking_power_w, 1)
        T = self.steady_temperatures(braking_power_w, ambient_c)
        return {
            "temperature_c": {s: float(v) for s, v in zip(self.states, T, strict=True)},
            "heat_flow_w": self.heat_flows_w(T, ambient_c),
        }

    def _initial_modal(self, initial_c: object, ambient_c: float) -> np.ndarray:
        if initial_c is None:  # free-roll steady state
            return self._modal_target(0.0, ambient_c)
        return self._Pinv @ self._initial(initial_c, ambient_c)

    def _initial(self, initial_c: object, ambient_c: float) -> np.ndarray:
        if initial_c is None:
            return self.steady_temperatures(0.0, ambient_c)
        T0 = np.asarray(initial_c, dtype=float)
        if T0.shape != (len(self.states),) or not np.all(np.isfinite(T0)):
            raise ValueError(f"initial temperatures must be {len(self.states)} finite values in °C, "
                             f"order {', '.join(self.states)}")
        return T0

    def step(self, temperatures_c: np.ndarray, dt_s: float, braking_power_w: float,
             ambient_c: float = DEFAULT_AMBIENT_C, heat_w: Mapping[str, float] | None = None) -> np.ndarray:
        """Exact state after ``dt_s`` seconds with the inputs held constant.

        ``heat_w`` replaces the constant sources of the named bodies for this step (a plant whose
        tyre hysteresis follows load and speed, say).
        """
        if not dt_s > 0:
            raise ValueError(f"time step must be > 0 s, got {dt_s}")
        target = self._modal_target(braking_power_w, ambient_c)
        if heat_w:
            change = np.zeros(len(self.states))
            for body, watts in heat_w.items():
                i = self._index[body]
                change[i] = watts - self.heat_w[i]
            target = target + self._G @ change / self.rates_per_s
        z = self._Pinv @ np.asarray(temperatures_c, dtype=float)
        decay = np.exp(-self.rates_per_s * dt_s)
        return self._P @ (target + decay * (z - target))

    def simulate_array(self, t_s: object, braking_power_w: object, initial_c: object = None,
                       ambient_c: float = DEFAULT_AMBIENT_C) -> np.ndarray:
        """Temperatures (len(t) × states, °C); power held over [t_k, t_k+1)."""
        return self._simulate(*_grid(t_s), braking_power_w, initial_c, ambient_c)

    def simulate(self, t_s: object, braking_power_w: object, initial_c: object = None,
                 ambient_c: float = DEFAULT_AMBIENT_C) -> pd.DataFrame:
        """Temperatures on ``t_s`` as a DataFrame indexed by ``t_s``, columns ``<state>_c``."""
        import pandas as pd  # here: the simulator steps the network without pandas (~0.5 s of import)

        t, h = _grid(t_s)
        T = self._simulate(t, h, braking_power_w, initial_c, ambient_c)
        return pd.DataFrame(T, index=pd.Index(t, name="t_s", copy=False), columns=self._column_index, copy=False)

    def _simulate(self, t: np.ndarray, h: np.ndarray, braking_power_w: object, initial_c: object,
                  ambient_c: float) -> np.ndarray:
        z0 = self._initial_modal(initial_c, ambient_c)
        lam = self.rates_per_s
        if np.ndim(braking_power_w) == 0:
            # One constant input: the closed-form trajectory, exact on any grid.
            target = self._modal_target(float(as_power_profile(braking_power_w, 1)[0]), ambient_c)
            return (target + np.exp(np.multiply.outer(t[0] - t, lam)) * (z0 - target)) @ self._P.T
        target = self._modal_target(as_power_profile(braking_power_w, t.size), ambient_c)
        # z_k+1 = a_k·z_k + (1 − a_k)·target_k, a_k = exp(−λ·h_k), per mode (thermal.recurrence)
        uniform = h.size > 0 and h.max() - h.min() <= 1e-9 * h[0]
        rate = lam * h[0] if uniform else np.multiply.outer(h, lam)   # one row for every step, or a row a step
        Z = first_order(rate, -np.expm1(-rate) * target[:-1], z0)
        return Z @ self._P.T

    def time_to_limit(self, braking_power_w: float, limits_c: Mapping[str, float],
                      initial_c: object = None, ambient_c: float = DEFAULT_AMBIENT_C) -> dict[str, float | None]:
        """Seconds until each limited state first reaches its limit at constant power.

        0.0 when it is already at or above it; None when it never gets there.
        """
        as_power_profile(braking_power_w, 1)
        T0 = self._initial(initial_c, ambient_c)
        z0 = self._Pinv @ T0
        target = self._modal_target(float(braking_power_w), ambient_c)

        def temperature(t: np.ndarray | float) -> np.ndarray:
            decay = np.exp(-np.multiply.outer(t, self.rates_per_s))
            return (target + decay * (z0 - target)) @ self._P.T

        horizon = 40.0 / self.rates_per_s.min()
        grid = np.concatenate([[0.0], np.geomspace(1e-3 / self.rates_per_s.max(), horizon, 6000)])
        path = temperature(grid)
        out: dict[str, float | None] = {}
        for state, limit in limits_c.items():
            j = self._index[state]
            if T0[j] >= limit:
                out[state] = 0.0
                continue
            above = np.nonzero(path[:, j] >= limit)[0]
            if above.size == 0:
                out[state] = None
                continue
            k = int(above[0])
            out[state] = _first_crossing(lambda t, j=j: temperature(t)[:, j], limit, grid[k - 1], grid[k])
        return out


def _first_crossing(path: Callable[[np.ndarray], np.ndarray], limit: float, below_s: float, above_s: float,
                    points: int = 1001, tol_s: float = 1e-6) -> float:
    """Where ``path`` (vectorised over time) first reaches ``limit`` between a time below it and one
    at or above it: the bracket cut on a grid of ``points`` until it is under ``tol_s`` wide.

    Not scipy.optimize.brentq: importing scipy.optimize costs 0.7 s (scipy.linalg and the rest of
    the package) in each test's process, which otherwise needs no scipy, for this one root.
    """
    a, b = float(below_s), float(above_s)
    while b - a > tol_s:
        times = np.linspace(a, b, points)
        reached = np.nonzero(path(times[1:]) >= limit)[0]
        k = int(reached[0]) + 1 if reached.size else points - 1   # rounding at b: keep b
        a, b = float(times[k - 1]), float(times[k])
    return b

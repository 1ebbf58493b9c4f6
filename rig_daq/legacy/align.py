"""Clock offsets of the thermocouple and camera PCs against the PLC's, found from the data.

An offset is (the source's clock − the PLC's clock) in seconds. Each comes from a body's energy
balance around brake-on, integrated once so that it is linear in its unknown coefficients:

- shoe: C_s·dT_s/dt = P_b − U_sb·(T_s − T_b) − U_sr·(T_s − T_r) − U_sa·(T_s − T∞), so
  T_s(u) = a + b·t + c·t² + k·∫P_b dt − m·∫T_s du + n·∫T_b du, with P_b the PLC's excess driving
  power, t = u − offset the PLC time of a thermocouple sample at u, and the rim's slow rise in c·t²;
- rim (camera A2): C_r·dT_r/dt = U_sr·(T_s − T_r) − U_rt·(T_r − T_t) − …, so T_r = a + b·t +
  k·∫T_s dt − m·∫T_r dv + n·∫T_t dv, with the shoe already aligned.

Each trial offset is fitted by least squares (coefficients of the wrong sign refused); the one
with the least residual wins, refined by a parabola. They measure when each body starts to
respond, so a junction that lags its body shows as offset.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import cumulative_trapezoid

SHOE_WINDOW_S = (-300.0, 900.0)    # around brake-on (PLC time)
RIM_WINDOW_S = (-1200.0, 1200.0)
SHOE_SPAN_S = 40.0                 # either side of the coarse estimate
STEP_S = 0.1
MAX_SAMPLES = 2400                 # thermocouple samples in the fit (10 Hz thinned)


def cumulative(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Running trapezoid integral of y over x, from 0."""
    return cumulative_trapezoid(y, x, initial=0.0)


def _standardised(x: np.ndarray, axis: int) -> np.ndarray:
    """Each regressor centred and scaled to unit spread along ``axis``: their raw sizes (J, °C·s, s²)
    differ by 1e10, which would leave the normal equations singular."""
    x = x - x.mean(axis=axis, keepdims=True)
    return x / np.maximum(np.sqrt((x ** 2).mean(axis=axis, keepdims=True)), 1e-300)


@dataclass(frozen=True)
class Estimate:
    offset_s: float | None      # None: the data did not tell
    why: str                    # how it was found, or why not


def _fit_residuals(y: np.ndarray, regressors: np.ndarray) -> np.ndarray:
    """1 − R² of y on [1, regressors…] for each candidate (``regressors``: candidates × regressors ×
    samples)."""
    x = _standardised(regressors, axis=2)
    yc = y - y.mean()
    xtx = np.einsum("cin,cjn->cij", x, x)
    xty = np.einsum("cin,n->ci", x, yc)
    try:
        beta = np.linalg.solve(xtx, xty[..., None])[..., 0]
    except np.linalg.LinAlgError:
        beta = np.stack([np.linalg.lstsq(a, b, rcond=None)[0] for a, b in zip(xtx, xty, strict=True)])
    residual = yc[None, :] - np.einsum("ci,cin->cn", beta, x)
    return (residual ** 2).sum(axis=1) / (float((yc ** 2).sum()) or 1.0)


def _refine(candidates: np.ndarray, cost: np.ndarray) -> float:
    """The minimum of ``cost``, refined by a parabola through it and its neighbours."""
    i = int(np.argmin(cost))
    if 0 < i < cost.size - 1:
        a, b, c = cost[i - 1], cost[i], cost[i + 1]
        denominator = a - 2 * b + c
        if denominator > 0:
            return float(candidates[i] + 0.5 * (a - c) / denominator * (candidates[1] - candidates[0]))
    return float(candidates[i])


def _coarse_shoe_onset(clock_s: np.ndarray, shoe: np.ndarray) -> float | None:
    """Where on its own clock the shoe starts its fastest rise: half its steepest 30 s slope, plus 15 s."""
    grid = np.arange(clock_s[0], clock_s[-1], 1.0)
    if grid.size < 120:
        return None
    level = np.interp(grid, clock_s, shoe)
    slopes = (level[30:] - level[:-30]) / 30.0
    steepest = float(slopes.max())
    if steepest < 0.005:   # °C/s: the shoe never rose like a braked shoe does
        return None
    first = int(np.flatnonzero(slopes > 0.5 * steepest)[0])
    return float(grid[first] + 15.0)


def thermocouple_offset(tc_clock: np.ndarray, shoe: np.ndarray, beam: np.ndarray | None, plc_clock: np.ndarray,
                        excess_w: np.ndarray, brake_on: float) -> Estimate:
    """The thermocouple PC's offset from the shoe's response to the PLC's excess driving power
    (``beam``, on the same clock, for the shoe's loss to it; None when not logged)."""
    onset = _coarse_shoe_onset(tc_clock, shoe)
    if onset is None:
        return Estimate(None, "the shoe shows no brake-on rise")
    energy = cumulative(plc_clock, np.clip(excess_w, 0.0, None))      # J
    own_heat = cumulative(tc_clock, shoe)                             # °C·s on the thermocouple clock
    beam_heat = None if beam is None else cumulative(tc_clock, beam)
    best = onset - brake_on
    # a coarse pass (0.5 s steps, samples thinned), then 0.05 s steps on every sample of the window
    for span, step, thin in ((SHOE_SPAN_S, 0.5, MAX_SAMPLES), (1.5, 0.05, None)):
        inside = np.flatnonzero((tc_clock >= brake_on + best + SHOE_WINDOW_S[0])
                                & (tc_clock <= brake_on + best + SHOE_WINDOW_S[1]))
        if inside.size < 100:
            return Estimate(None, "too few thermocouple samples around brake-on")
        if thin:
            inside = inside[::max(1, inside.size // thin)]
        u, y = tc_clock[inside], shoe[inside]
        candidates = best + np.arange(-span, span + 1e-9, step)
        t = u[None, :] - candidates[:, None]            # PLC time of each sample, per candidate
        columns = [t - brake_on, (t - brake_on) ** 2 / 1e3, np.interp(t, plc_clock, energy),
                   np.broadcast_to(own_heat[inside], t.shape)]
        if beam_heat is not None:
            columns.append(np.broadcast_to(beam_heat[inside], t.shape))
        cost = _fit_residuals(y, np.stack(columns, axis=1))
        best = _refine(candidates, cost)
    return Estimate(best, f"shoe's response to brake-on (residual {cost.min():.3%} of its variance)")


def camera_offset(cam_clock: np.ndarray, rim: np.ndarray, tyre: np.ndarray, shoe_plc_time: np.ndarray,
                  shoe: np.ndarray, brake_on: float, span: tuple[float, float]) -> Estimate:
    """The camera's offset from the rim's response to the aligned shoe; trial offsets over ``span``
    (steps of a sixth of the image interval), then 0.1 s around the best."""
    grid = np.arange(shoe_plc_time[0], shoe_plc_time[-1], 1.0)
    if grid.size < 2 or grid[0] > brake_on + RIM_WINDOW_S[0] or grid[-1] < brake_on + RIM_WINDOW_S[1]:
        return Estimate(None, "the thermocouple log does not cover the rim's brake-on window")
    shoe_heat = cumulative(grid, np.interp(grid, shoe_plc_time, shoe))
    rim_heat, tyre_heat = cumulative(cam_clock, rim), cumulative(cam_clock, tyre)
    interval = float(np.median(np.diff(cam_clock))) if cam_clock.size > 1 else 30.0

    keep = np.ones(cam_clock.size, dtype=bool)   # images not set aside as misdated

    def fit(offset: float, base_offset: float) -> tuple[np.ndarray, np.ndarray] | None:
        """(indices, residuals) of the window's images at ``offset``; None for an unphysical fit."""
        base = cam_clock - base_offset
        inside = np.flatnonzero(keep & (base >= brake_on + RIM_WINDOW_S[0]) & (base <= brake_on + RIM_WINDOW_S[1]))
        if inside.size < 12:
            return None
        t = cam_clock[inside] - offset
        x = _standardised(np.column_stack([t - brake_on, np.interp(t, grid, shoe_heat), rim_heat[inside],
                                           tyre_heat[inside]]), axis=0)
        y = rim[inside] - rim[inside].mean()
        beta = np.linalg.lstsq(x, y, rcond=None)[0]
        if beta[1] <= 0 or beta[2] > 0 or beta[3] < 0:   # heat flows shoe → rim → tyre and air
            return None
        return inside, (y - x @ beta) / (np.sqrt(float((y ** 2).mean())) or 1.0)

    def costs(candidates: np.ndarray, fixed_at: float | None) -> np.ndarray:
        out = np.full(candidates.size, np.inf)
        for k, offset in enumerate(candidates):
            result = fit(offset, offset if fixed_at is None else fixed_at)
            if result is not None:
                out[k] = float((result[1] ** 2).mean())
        return out

    coarse_step = max(interval / 6.0, STEP_S)
    coarse = np.arange(span[0], span[1] + 1e-9, coarse_step)
    first = costs(coarse, None)
    if not np.isfinite(first).any():
        return Estimate(None, "no camera images fit the rim's response around brake-on")
    best = float(coarse[int(np.argmin(first))])
    set_aside = 0
    for attempt in range(2):
        for _ in range(2):   # 0.1 s steps on the samples of the best so far; then once more, centred on the answer
            fine = best + np.arange(-2 * coarse_step, 2 * coarse_step + 1e-9, STEP_S)
            second = costs(fine, best)
            if not np.isfinite(second).any():
                return Estimate(None, "no camera images fit the rim's response around brake-on")
            best = _refine(fine, np.where(np.isfinite(second), second, np.nanmax(second[np.isfinite(second)])))
        # an image stamped a second or so off (a PC that saved it late) stands out of the fit: set it aside once
        result = fit(best, best)
        if attempt or result is None:
            break
        inside, residual = result
        spread = 1.4826 * float(np.median(np.abs(residual - np.median(residual))))
        outliers = inside[np.abs(residual) > 6.0 * spread] if spread > 0 else inside[:0]
        if outliers.size == 0 or outliers.size > inside.size // 10:
            break
        keep[outliers] = False
        set_aside = int(outliers.size)
    aside = f"; {set_aside} image(s) set aside as misdated" if set_aside else ""
    return Estimate(best, f"rim's response to the shoe (residual {np.min(second):.3%} of its variance{aside})")

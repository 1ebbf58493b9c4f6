"""First-order linear recurrences z[k+1] = exp(−r[k])·z[k] + b[k], in numpy, in closed form.

The thermal models' exact steps (a mode of the network, a lag of the maximum-tyre model) are such
recurrences. scipy.signal's lfilter runs one in C, but importing scipy.signal (with the scipy.stats
it pulls in) costs ~1.5 s in every process that fits, and it takes a constant coefficient only.

Within a window over which the decay Σ r stays under ``MAX_DECAY`` (e-folds),
z_n = E_n·(z_s + Σ_j<n b_j / E_j+1) with E_n = exp(−Σ_s≤i<n r_i): a cumulative sum, and each
window starts from the last one's end. Terms stay below exp(MAX_DECAY) ≈ 1e217, far from overflow.
"""

from __future__ import annotations

import numpy as np

MAX_DECAY = 500.0


def first_order(rate: np.ndarray | float, drive: np.ndarray, z0: np.ndarray | float) -> np.ndarray:
    """z (N+1 × …) for z[0] = z0, z[k+1] = exp(−rate[k])·z[k] + drive[k].

    ``drive`` is N × … (a column per mode); ``rate`` (≥ 0: one step's decay in e-folds) is the same,
    or one row (a float for one column) that holds for every step.
    """
    drive = np.asarray(drive, dtype=float)
    rate = np.asarray(rate, dtype=float)
    n = drive.shape[0]
    every_step = rate.ndim < drive.ndim
    z = np.empty((n + 1,) + drive.shape[1:])
    z[0] = z0
    if n == 0:
        return z
    fastest = np.full(n, rate.max(initial=0.0)) if every_step else rate.reshape(n, -1).max(axis=1, initial=0.0)
    reach = np.concatenate([[0.0], np.cumsum(fastest)])   # the fastest column's decay from the start
    start = 0
    while start < n:
        # the steps [start, end) whose decay from ``start`` the window's exponentials can carry
        end = max(int(np.searchsorted(reach, reach[start] + MAX_DECAY, side="right")) - 1, start + 1)
        step = rate if every_step else rate[start]
        if end == start + 1:   # one step: as written (its decay alone may be past the window's)
            z[end] = np.exp(-step) * z[start] + drive[start]
        else:
            if every_step:
                decay = np.multiply.outer(np.arange(1.0, end - start + 1.0), rate)
            else:
                decay = np.cumsum(rate[start:end], axis=0)
            e = np.exp(-decay)   # E_j+1: the decay from ``start`` to step j's end
            window = z[start + 1:end + 1]
            np.cumsum(drive[start:end] / e, axis=0, out=window)
            window += z[start]
            window *= e
        start = end
    return z

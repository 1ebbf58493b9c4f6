"""Plots of simulated temperatures (PNG, no display needed)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

COLOURS = {"beam": "tab:blue", "shoe": "tab:red", "virtual": "tab:purple", "rim": "tab:green",
           "tyre": "tab:orange", "tyre_max": "tab:brown"}
LIMIT_LABELS = {"shoe": "brake limit", "tyre": "tyre limit"}


def plot_temperatures(df: pd.DataFrame, path: str | Path, title: str,
                      limits_c: Mapping[str, float]) -> Path:
    """Temperatures (columns ``<state>_c``, index in s) against time in h:mm, with the limits dashed."""
    from rig_daq.timeaxis import hour_axis

    path = Path(path)
    fig, ax = plt.subplots(figsize=(10, 5.5), dpi=110)
    seconds = df.index.to_numpy(dtype=float)   # seconds; the axis says h:mm
    for column in df.columns:
        state = column.removesuffix("_c")
        ax.plot(seconds, df[column], label=state, color=COLOURS.get(state), lw=2)
    for state, limit in limits_c.items():
        ax.axhline(limit, color=COLOURS.get(state, "k"), ls="--", lw=1.2)
        ax.annotate(f"{LIMIT_LABELS.get(state, state)} {limit:g} °C", (seconds[0], limit),
                    xytext=(4, 3), textcoords="offset points", color=COLOURS.get(state, "k"))
    hour_axis(ax, float(seconds[-1] - seconds[0]))
    ax.set_xlabel("time (h:mm)")
    ax.set_ylabel("temperature (°C)")
    ax.set_title(title)
    ax.set_xlim(seconds[0], seconds[-1])
    ax.grid(alpha=0.3)
    ax.legend(loc="center right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path

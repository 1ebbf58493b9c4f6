"""A plan as `rig-daq plan show --json` and the service's plan page read it: each cell's state, run
and key figures, the next cell (and whether its wheel is a change), and the fit once done."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from .cells import ABORTED, DONE, RUNNING, TO_DO, last_wheel, next_cell, runs_of, states
from .file import Plan

if TYPE_CHECKING:
    from rig_daq.schema import RunMeta


def plan_view(data_dir: Path, plan: Plan, figures: bool = True, runs: list[RunMeta] | None = None) -> dict[str, Any]:
    """``{"name", "cells": [{"wheel", "power_w", "repeat", "status", "run_id", …}], …}``; ``runs``: the
    data folder's (read here when None; one reading serves a list of plans)."""
    from .cells import figures as key_figures

    runs = runs_of(data_dir) if runs is None else runs
    cells = states(plan, runs)
    upcoming = next_cell(cells)
    before = last_wheel(runs)
    out = []
    for c in cells:
        entry = c.as_json()
        if figures and c.run is not None:
            entry["figures"] = key_figures(c.run, data_dir)
        out.append(entry)
    return {
        "name": plan.name, "rig": plan.rig, "wheels": list(plan.wheels), "powers_w": list(plan.powers_w),
        "repeats": plan.repeats, "free_roll_h": plan.free_roll_h, "braking_h": plan.braking_h,
        "created_utc": plan.created_utc, "created_by": plan.created_by, "cells": out,
        "counts": {s: sum(c.status == s for c in cells) for s in (TO_DO, RUNNING, DONE, ABORTED)},
        "next": None if upcoming is None else {**upcoming.cell.as_json(), "cell": cells.index(upcoming) + 1,
                                               "wheel_before": before, "wheel_changes": before != upcoming.cell.wheel},
        "done": plan.done, "complete": all(c.status == DONE for c in cells), "accepted": plan.accepted}

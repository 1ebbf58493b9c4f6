"""Each cell of a plan as its runs left it (`to do`, `running`, `done`, `aborted`), the next cell to
run, and the wheel a person must confirm when it changes from the last test's."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rig_daq.protocol.request import OPERATOR_MAX_CHARS
from rig_daq.record import RunRecord, read_meta
from rig_daq.schema import RunMeta
from rig_daq.store.publish import run_folders

from .file import Cell, Plan, PlanError, editing, load_plan, now_utc, save_plan

TO_DO, RUNNING, DONE, ABORTED = "to do", "running", "done", "aborted"


@dataclass
class CellState:
    """A cell and its runs (oldest first): the run that decides its status, and an acceptance if any."""

    cell: Cell
    status: str
    run: RunMeta | None = None
    runs: tuple[str, ...] = ()
    accepted: dict[str, Any] | None = None

    @property
    def still_to_run(self) -> bool:
        """An aborted cell runs again until a person accepts its run."""
        return self.status in (TO_DO, ABORTED)

    def as_json(self) -> dict[str, Any]:
        return {**self.cell.as_json(), "status": self.status, "run_id": self.run.id if self.run else None,
                "runs": list(self.runs), "accepted": self.accepted}


def runs_of(data_dir: Path) -> list[RunMeta]:
    """Every run of the data folder, oldest first (by start; a run never started sorts first)."""
    metas = [m for f in run_folders(data_dir, "run.json") if (m := read_meta(f)) is not None and m.id]
    return sorted(metas, key=lambda m: (m.started_utc or "", m.id))


def plan_key(meta: RunMeta) -> tuple[str, Cell] | None:
    """The plan and cell a run was started for (run.json's plan), or None."""
    p = meta.plan
    try:
        return (str(p["name"]), Cell.from_json(p)) if isinstance(p, dict) else None
    except (KeyError, TypeError, ValueError):
        return None


def states(plan: Plan, runs: list[RunMeta]) -> list[CellState]:
    """Each cell's state: running while a run of it runs; done by a completed run or an accepted one;
    aborted when its last run stopped early (or was interrupted) and nobody accepted it; else to do."""
    mine: dict[Cell, list[RunMeta]] = {}
    for meta in runs:
        key = plan_key(meta)
        if key is not None and key[0] == plan.name:
            mine.setdefault(key[1], []).append(meta)
    out = []
    for cell in plan.cells():
        its = mine.get(cell, [])
        ids = tuple(m.id for m in its)
        running = [m for m in its if m.outcome == "running"]
        completed = [m for m in its if m.outcome == "completed"]
        accepted = [(m, a) for m in its if (a := plan.acceptance(m.id)) is not None]
        if running:
            out.append(CellState(cell, RUNNING, running[-1], ids))
        elif completed:
            out.append(CellState(cell, DONE, completed[-1], ids))
        elif accepted:
            out.append(CellState(cell, DONE, accepted[-1][0], ids, accepted[-1][1]))
        elif its:
            out.append(CellState(cell, ABORTED, its[-1], ids))
        else:
            out.append(CellState(cell, TO_DO))
    return out


def next_cell(cells: list[CellState]) -> CellState | None:
    """The first cell still to run, in the plan's order; None when every cell is done."""
    return next((c for c in cells if c.still_to_run), None)


def last_wheel(runs: list[RunMeta]) -> str | None:
    """The wheel of the data folder's last test on this rig (imported runs were on another)."""
    tested = [m for m in runs if m.source in ("rig", "simulated") and m.wheel]
    return tested[-1].wheel if tested else None


@dataclass(frozen=True)
class NextTest:
    """What `rig-daq run --plan` and `POST /runs {plan}` start: the cell, and the last test's wheel
    when it was another (a person then confirms the wheel on the rig)."""

    plan: Plan
    cell: Cell
    index: int                  # 1-based, of len(plan.cells())
    wheel_before: str | None    # set when the wheel changes: the one the last test ran

    @property
    def wheel_changes(self) -> bool:
        return self.wheel_before != self.cell.wheel

    @property
    def before_words(self) -> str:
        return f"the last test ran {self.wheel_before}" if self.wheel_before else "no test ran here before"

    def run_json(self) -> dict[str, Any]:
        """run.json's plan key."""
        return {"name": self.plan.name, **self.cell.as_json(), "cell": self.index, "cells": len(self.plan.cells())}


def next_test(plan: Plan, runs: list[RunMeta], *, power_w: float | None = None, free_roll_h: float | None = None,
              braking_h: float | None = None) -> NextTest:
    """The plan's next cell; PlanError when every cell is done, a cell is running, or a value given
    disagrees with the plan's (the plan sets the power and the durations)."""
    cells = states(plan, runs)
    busy = [c for c in cells if c.status == RUNNING]
    if busy:
        raise PlanError(f"plan {plan.name}: {busy[0].cell.label} is running (run {busy[0].run.id}); one test at a "
                        "time", {"plan": "a cell is running"})
    upcoming = next_cell(cells)
    if upcoming is None:
        raise PlanError(f"plan {plan.name} is done: every one of its {len(cells)} cells has its run",
                        {"plan": "done"})
    problems = {}
    for key, what, given, planned, unit in (
            ("braking_power_w", "braking power", power_w, upcoming.cell.power_w, "W"),
            ("free_roll_h", "free-roll time", free_roll_h, plan.free_roll_h, "h"),
            ("braking_h", "braking time", braking_h, plan.braking_h, "h")):
        if given is not None and given != planned:
            problems[key] = (f"the plan's next cell ({upcoming.cell.label}) has a {what} of {planned:g} {unit}, "
                             f"not {given:g}: leave it out, or run the test outside the plan")
    if problems:
        raise PlanError("; ".join(problems.values()), problems)
    return NextTest(plan, upcoming.cell, cells.index(upcoming) + 1, last_wheel(runs))


def confirm_wheel(upcoming: NextTest, wheel: str | None) -> None:
    """PlanError unless the wheel said (`--wheel`, the page's confirmation) is the cell's; when the
    wheel changes from the last test's, saying it is required: only a person knows what is mounted."""
    cell = upcoming.cell
    if wheel is not None and wheel != cell.wheel:
        raise PlanError(f"the plan's next cell is {cell.label}: the wheel is {cell.wheel}, not {wheel}",
                        {"wheel": f"the cell's wheel is {cell.wheel}"})
    if wheel is None and upcoming.wheel_changes:
        raise PlanError(f"the plan's next cell is {cell.label}; {upcoming.before_words}: mount the {cell.wheel} "
                        f"wheel and confirm it (rig-daq run --wheel {cell.wheel}; wheel in POST /runs)",
                        {"wheel": f"confirm that the {cell.wheel} wheel is on the rig"})


def figures(meta: RunMeta, data_dir: Path) -> dict[str, Any] | None:
    """A finished run's key figures for the plan's matrix: the maximum shoe and tyre, and its trip."""
    if meta.outcome == "running":
        return None
    try:
        row = RunRecord(Path(data_dir) / meta.id, meta).figures()
    except Exception:   # a folder damaged by hand: the matrix shows the cell without its figures
        return None
    return {"shoe_max_c": row.get("shoe_max_c"), "tyre_avg_max_c": row.get("tyre_avg_max_c"),
            "outcome": meta.outcome, "trip": meta.abort_reason}


def accept(data_dir: Path, name: str, run_id: str, reason: str, by: str) -> dict[str, Any]:
    """Take an aborted run as its cell's result (the cell is done), with the reason and who said so;
    PlanError unless ``run_id`` is a run of one of the plan's cells and it stopped early."""
    if not isinstance(reason, str) or not reason.strip() or len(reason) > OPERATOR_MAX_CHARS:
        raise PlanError(f"the reason to accept a run is text of 1 to {OPERATOR_MAX_CHARS} characters",
                        {"reason": "required"})
    with editing(data_dir, name):
        plan = load_plan(data_dir, name)
        meta = next((m for m in runs_of(data_dir) if m.id == run_id), None)
        key = None if meta is None else plan_key(meta)
        if key is None or key[0] != name or key[1] not in plan.cells():
            raise PlanError(f"run {run_id} is not a run of a cell of plan {name}", {"run_id": "not the plan's"})
        cell = key[1]
        if meta.outcome not in ("aborted", "interrupted"):
            raise PlanError(f"run {run_id} is {meta.outcome}: only a run that stopped early is accepted",
                            {"run_id": meta.outcome})
        if plan.acceptance(run_id) is not None:
            raise PlanError(f"run {run_id} is accepted already", {"run_id": "accepted already"})
        entry = {**cell.as_json(), "run_id": run_id, "reason": reason.strip(), "by": by, "utc": now_utc(),
                 "outcome": meta.outcome, "abort_reason": meta.abort_reason}
        plan.accepted.append(entry)
        save_plan(data_dir, plan)
    return entry

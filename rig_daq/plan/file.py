"""A programme of tests: wheels × braking powers × repeats, kept as `DATA_DIR/plans/NAME.json`
(replaced atomically, edited under a lock) and published to the lab's store beside the rig's runs."""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import re
import shutil
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from rig_daq.config import ProtocolConfig
from rig_daq.protocol.request import OPERATOR_MAX_CHARS, RequestError, TestRequest, validate
from rig_daq.runfolder import NotOurs, replace_atomically, write_json
from rig_daq.store.publish import rig_folder

PLANS = "plans"                  # the data folder's (and each rig's folder in the store's) folder of plans
PLAN_VERSION = 1
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")
MAX_REPEATS, MAX_CELLS = 20, 400


class PlanError(RequestError):
    """A plan that cannot be made, read or followed as asked; changes nothing (``fields`` as RequestError's)."""


@dataclass(frozen=True, order=True)
class Cell:
    """One test of the plan: a wheel at a braking power, the ``repeat``-th time."""

    wheel: str
    power_w: float
    repeat: int = 1

    @property
    def label(self) -> str:
        return f"{self.wheel} at {self.power_w:g} W, repeat {self.repeat}"

    def as_json(self) -> dict[str, Any]:
        return {"wheel": self.wheel, "power_w": self.power_w, "repeat": self.repeat}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Cell:
        return cls(str(data["wheel"]), float(data["power_w"]), int(data.get("repeat", 1)))


@dataclass
class Plan:
    """The plan file. ``accepted``: aborted runs a person took as their cell's result, with the reason;
    ``done``: the fit made when the last cell was done (its report folder, outcome and RMSE)."""

    name: str
    rig: str
    wheels: tuple[str, ...]
    powers_w: tuple[float, ...]
    repeats: int
    free_roll_h: float
    braking_h: float
    created_utc: str
    created_by: str = ""
    accepted: list[dict[str, Any]] = field(default_factory=list)
    done: dict[str, Any] | None = None
    plan_version: int = PLAN_VERSION

    def cells(self) -> list[Cell]:
        """In the order they run: each wheel in turn, its powers in the order given, each repeat."""
        return [Cell(w, p, r) for w in self.wheels for p in self.powers_w for r in range(1, self.repeats + 1)]

    def acceptance(self, run_id: str) -> dict[str, Any] | None:
        return next((a for a in self.accepted if a.get("run_id") == run_id), None)

    def as_json(self) -> dict[str, Any]:
        return {**asdict(self), "wheels": list(self.wheels), "powers_w": list(self.powers_w)}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Plan:
        return cls(name=str(data["name"]), rig=str(data.get("rig", "")), wheels=tuple(data["wheels"]),
                   powers_w=tuple(float(p) for p in data["powers_w"]), repeats=int(data["repeats"]),
                   free_roll_h=float(data["free_roll_h"]), braking_h=float(data["braking_h"]),
                   created_utc=str(data.get("created_utc", "")), created_by=str(data.get("created_by", "")),
                   accepted=list(data.get("accepted", [])), done=data.get("done"),
                   plan_version=int(data.get("plan_version", PLAN_VERSION)))


def now_utc() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def plan_path(data_dir: Path, name: str) -> Path:
    """Where plan ``name`` is kept; PlanError for a name that is not one (a path, a dot file, …)."""
    if not isinstance(name, str) or not NAME.fullmatch(name):
        raise PlanError(f"a plan's name is 1 to 64 letters, digits, '.', '_' or '-', starting with a letter or "
                        f"digit; got {name!r:.80}", {"plan": "not a plan name"})
    return Path(data_dir) / PLANS / f"{name}.json"


def new_plan(data_dir: Path, name: str, wheels: Sequence[str], powers_w: Sequence[float], repeats: int,
             free_roll_h: float | None, braking_h: float | None, protocol: ProtocolConfig, rig: str,
             by: str = "") -> Plan:
    """A new plan, checked cell by cell as a test request is (the wheels, powers and durations), then
    written; PlanError lists every problem and writes nothing, as it does for a name already taken."""
    path = plan_path(data_dir, name)
    problems: dict[str, str] = {}

    def problem(key: str, message: str) -> None:
        if message not in problems.get(key, ""):
            problems[key] = f"{problems[key]}; {message}" if key in problems else message

    if not wheels:
        problem("wheels", "give at least one wheel")
    if len(set(wheels)) < len(wheels):
        problem("wheels", f"a wheel is named twice: {', '.join(wheels)}")
    if not powers_w:
        problem("powers_w", "give at least one braking power")
    if len(set(powers_w)) < len(powers_w):
        problem("powers_w", f"a power is named twice: {', '.join(f'{p:g}' for p in powers_w)}")
    if not isinstance(repeats, int) or not 1 <= repeats <= MAX_REPEATS:
        problem("repeats", f"repeats must be a whole number from 1 to {MAX_REPEATS}, got {repeats!r}")
    elif len(wheels) * len(powers_w) * repeats > MAX_CELLS:
        problem("repeats", f"{len(wheels) * len(powers_w) * repeats} cells: a plan holds at most {MAX_CELLS}")
    if len(by) > OPERATOR_MAX_CHARS:
        problem("created_by", f"at most {OPERATOR_MAX_CHARS} characters")
    filled = None
    for wheel in wheels or [""]:   # the request's own checks: one rule for a plan's cell and a test
        for power in powers_w or [0.0]:
            try:
                filled, _ = validate(TestRequest(wheel, power, free_roll_h, braking_h), protocol)
            except RequestError as exc:
                for key, message in exc.fields.items():
                    problem({"wheel": "wheels", "braking_power_w": "powers_w"}.get(key, key), message)
    if problems:
        raise PlanError("; ".join(problems.values()), problems)
    assert filled is not None
    plan = Plan(name, rig, tuple(wheels), tuple(float(p) for p in powers_w), repeats, filled.free_roll_h,
                filled.braking_h, now_utc(), by)
    with editing(data_dir, name):
        if path.exists() or path.is_symlink():
            raise PlanError(f"a plan {name!r} exists already in {path.parent}; nothing was written",
                            {"plan": "taken"})
        save_plan(data_dir, plan)
    return plan


def load_plan(data_dir: Path, name: str) -> Plan:
    """Plan ``name`` of the data folder; PlanError naming the plans there when it has none by that name."""
    path = plan_path(data_dir, name)
    try:
        plan = Plan.from_json(json.loads(path.read_text()))
        if plan.name != name or not 0 < len(plan.cells()) <= MAX_CELLS:
            raise ValueError(f"it names plan {plan.name!r} of {len(plan.cells())} cells (at most {MAX_CELLS})")
        return plan
    except FileNotFoundError:
        known = [p.name for p in list_plans(data_dir)]
        raise PlanError(f"no plan {name!r} in {Path(data_dir)}; "
                        + (f"its plans: {', '.join(known)}" if known else "it has none (rig-daq plan new)"),
                        {"plan": "no such plan"}) from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise PlanError(f"{path} cannot be read as a plan ({exc})", {"plan": "unreadable"}) from None


def list_plans(data_dir: Path) -> list[Plan]:
    """The data folder's plans, by name; a file that cannot be read is left out."""
    plans = []
    for path in sorted((Path(data_dir) / PLANS).glob("*.json")):
        if NAME.fullmatch(path.stem):
            with contextlib.suppress(OSError, ValueError, KeyError, TypeError):
                plans.append(Plan.from_json(json.loads(path.read_text())))
    return plans


def save_plan(data_dir: Path, plan: Plan) -> None:
    """The plan file, replaced atomically (a link or a folder in its place is refused: NotOurs)."""
    path = plan_path(data_dir, plan.name)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json(path, plan.as_json())


@contextlib.contextmanager
def editing(data_dir: Path, name: str) -> Iterator[None]:
    """Hold plan ``name``'s lock (`plans/.NAME.lock`): one read-change-write at a time, across processes."""
    path = plan_path(data_dir, name)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path.with_name(f".{name}.lock"), os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def publish_plan(data_dir: Path, name: str, store: Path | None) -> str | None:
    """The plan file (and its report folder, once made) copied to `STORE/rig=<rig>/plans/`; never
    raises: a failure is returned in words (`rig-daq store sync` publishes it again)."""
    if store is None:
        return None
    try:
        plan = load_plan(data_dir, name)
        target = rig_folder(store, plan.rig) / PLANS
        target.mkdir(parents=True, exist_ok=True)
        replace_atomically(target / f"{name}.json", lambda tmp: shutil.copyfile(plan_path(data_dir, name), tmp))
        report = report_folder(data_dir, name)
        if report.is_dir():
            replace_atomically(target / report.name, lambda tmp: shutil.copytree(report, tmp), folder=True)
    except (PlanError, NotOurs, OSError) as exc:
        return f"plan {name} not published to {store}: {exc}"
    return None


def report_folder(data_dir: Path, name: str) -> Path:
    """Where the plan's fit (report.md, summary.json, plots) is kept."""
    return plan_path(data_dir, name).with_name(f"{name}.report")


def publish_plans(data_dir: Path, store: Path | None) -> list[str]:
    """Every plan of the data folder published (`rig-daq store sync`, the service's sync); the problems."""
    return [p for plan in list_plans(data_dir) if (p := publish_plan(data_dir, plan.name, store))]


"""When a plan's last cell is done: the fit of its runs, as `rig-daq analyze` makes it (in a process
of its own, at low priority, so a service's next test and any abort never wait on it), its report kept
with the plan, and the word that the plan is done."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rig_daq.config import RigConfig
from rig_daq.notify import tell_plan_done
from rig_daq.runfolder import replace_atomically

from .cells import DONE, runs_of, states
from .file import editing, load_plan, now_utc, publish_plan, report_folder, save_plan

FIT_TIMEOUT_S = 3600.0
FITTING, FITTED, NOT_FITTED = "fitting", "fitted", "not fitted"


def _alive(pid: Any) -> bool:
    try:
        os.kill(int(pid), 0)
    except (OSError, ValueError, TypeError):
        return False
    return True


def _claim(data_dir: Path, name: str) -> list[Path] | None:
    """The folders to fit when every cell is done and nobody fits the plan yet (marked "fitting"
    with this process's pid, under the plan's lock); else None."""
    with editing(data_dir, name):
        plan = load_plan(data_dir, name)
        done = plan.done or {}
        if done.get("outcome") in (FITTED, NOT_FITTED) or (done.get("outcome") == FITTING and _alive(done.get("pid"))):
            return None
        cells = states(plan, runs_of(data_dir))
        if not cells or any(c.status != DONE for c in cells):
            return None
        plan.done = {"outcome": FITTING, "pid": os.getpid(), "utc": now_utc()}
        save_plan(data_dir, plan)
    return [Path(data_dir) / c.run.id for c in cells if c.run is not None]


def analyze_command(folders: list[Path], out: Path) -> list[str]:
    """`rig-daq analyze` of the plan's runs, niced where the OS has `nice`."""
    command = [sys.executable, "-m", "rig_daq", "analyze", *map(str, folders), "--out", str(out), "--json"]
    nice = shutil.which("nice")
    return [nice, "-n", "10", *command] if nice else command


def finish_if_done(data_dir: Path, name: str, config: RigConfig,
                   say: Callable[[str], None] | None = None) -> dict[str, Any] | None:
    """The plan's fit once its last cell is done (None before, or when it is made already): the
    report in `plans/NAME.report/`, the outcome in the plan file, published, and announced."""
    folders = _claim(data_dir, name)
    if folders is None:
        return None
    say = say or (lambda _text: None)
    say(f"plan {name} is done: fitting its {len(folders)} runs (as rig-daq analyze would)…")
    report = report_folder(data_dir, name)
    work = report.with_name(f".{report.name}.{os.getpid()}.tmp")
    shutil.rmtree(work, ignore_errors=True)
    try:
        # in the data folder, by the runs' names: what it says names runs, never the server's paths
        answer = subprocess.run(analyze_command([Path(f.name) for f in folders], work.resolve()), capture_output=True,
                                text=True, timeout=FIT_TIMEOUT_S, check=False, cwd=data_dir)
        summary = json.loads(answer.stdout) if answer.returncode == 0 else None
        failed = None if summary is not None else (answer.stderr.strip().splitlines() or ["no word"])[-1]
    except (OSError, subprocess.TimeoutExpired, ValueError) as exc:
        summary, failed = None, f"the fit did not finish: {exc}"
    done: dict[str, Any] = {"utc": now_utc(), "runs": [f.name for f in folders]}
    if summary is not None:
        replace_atomically(report, lambda tmp: shutil.move(work, tmp), folder=True)
        done |= {"outcome": FITTED, "report": f"{report.parent.name}/{report.name}",
                 "rmse_pct": summary["rmse_pct"]["overall"], "method": summary.get("method"),
                 "left_out": [s["reason"] for s in summary.get("skipped", [])]}
    else:
        shutil.rmtree(work, ignore_errors=True)
        done |= {"outcome": NOT_FITTED, "reason": failed.removeprefix("rig-daq analyze: error: ")}
    with editing(data_dir, name):
        plan = load_plan(data_dir, name)
        plan.done = done
        save_plan(data_dir, plan)
    problem = publish_plan(data_dir, name, config.store.path)
    if problem:
        say(f"warning: {problem}")
    text = done_words(name, plan.rig or config.rig.resolved, done)
    say(text)
    tell_plan_done(data_dir, config, plan, text)
    return done


def after_test(data_dir: Path, name: str, config: RigConfig, say: Callable[[str], None]) -> None:
    """After a test of the plan (or an acceptance): the plan file to the store, and its fit once the
    last cell is done. Problems are said (``say``), never raised."""
    problem = publish_plan(data_dir, name, config.store.path)
    if problem:
        say(f"warning: {problem}")
    finish_if_done(data_dir, name, config, say)


def done_words(name: str, rig: str, done: dict[str, Any]) -> str:
    """In words, for a person and for the word to the technician (the report in the data folder, not
    the server's path)."""
    runs = len(done.get("runs", []))
    if done["outcome"] == FITTED:
        return (f"rig {rig}: plan {name} is done ({runs} runs); the fit's overall RMSE is {done['rmse_pct']:.2f} %; "
                f"report: {done['report']}/report.md in the data folder")
    return f"rig {rig}: plan {name} is done ({runs} runs); its runs could not be fitted: {done['reason']}"

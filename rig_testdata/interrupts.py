"""Ctrl-C drills: `rig-daq run --sim` sent SIGINT at a chosen moment of a phase, as a terminal does.

The drill waits on the run's own files (run.json's phase, plc.csv's last whole row), never on a
fixed sleep, then signals the run's whole process group. The verdict reads events.csv: after
"abort: operator interrupt" the three safe-stop confirmations, or the note that the PLC's
heartbeat watchdog takes over, then "aborted". `burning` keeps every core busy meanwhile.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

PHASES = ("checks", "loading", "spin-up", "free-roll", "braking")
# how far into each phase (test seconds) a drill may aim: inside the phase on the simulator's rig
REACH_S = {"checks": 0.0, "loading": 12.0, "spin-up": 20.0, "free-roll": 60.0, "braking": 60.0}
SAFE_STOP = ["safe stop: brake released", "safe stop: wheel stopped", "safe stop: axle unloaded"]
WATCHDOG = "heartbeat watchdog releases the brake"
SHORT = ("--free-roll-h", "0.03", "--braking-h", "0.03")
SPEED = {"checks": 10.0, "loading": 20.0, "spin-up": 30.0, "free-roll": 40.0, "braking": 40.0}   # × real time


@dataclass
class Interrupted:
    aimed: str                      # the phase aimed at
    hit: str | None                 # the phase the abort landed in (events.csv)
    at_t_s: float | None            # the test time of the abort
    returncode: int
    ending: list[str] = field(default_factory=list)   # events.csv from the abort on
    stderr: str = ""

    @property
    def confirmed(self) -> bool:
        return [m for m in self.ending if m in SAFE_STOP] == SAFE_STOP

    @property
    def watchdog(self) -> bool:
        return any(WATCHDOG in m for m in self.ending)

    @property
    def ok(self) -> bool:
        return (self.returncode == 3 and bool(self.ending) and self.ending[0] == "abort: operator interrupt"
                and self.ending[-1] == "aborted" and (self.confirmed or self.watchdog)
                and "Traceback" not in self.stderr)


@contextmanager
def burning(n: int | None = None) -> Iterator[None]:
    """``n`` processes (default: one per core) spinning flat out."""
    burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n or os.cpu_count() or 1)]
    try:
        yield
    finally:
        for b in burners:
            b.kill()
            b.wait()


def _phase(out: Path) -> str | None:
    try:
        return json.loads(next(out.glob("*/run.json")).read_text()).get("phase")
    except (StopIteration, OSError, ValueError):   # not made yet; run.json is replaced whole, never half
        return None


def _last_t_s(out: Path) -> float | None:
    """The test time of plc.csv's last whole row (the file is written a whole row at a time)."""
    try:
        with open(next(out.glob("*/plc.csv")), "rb") as handle:
            lines = handle.read().splitlines()
    except (StopIteration, OSError):
        return None
    rows = [line for line in lines[1:] if line]
    return float(rows[-1].split(b",", 1)[0]) if rows else None


def _wait(proc: subprocess.Popen, deadline: float, done: Callable[[], bool]) -> bool:
    while proc.poll() is None and time.monotonic() < deadline:
        if done():
            return True
        time.sleep(0.005)   # a poll of the files' state, not a wait for time to pass
    return False


def interrupt(out: Path, phase: str, rng: random.Random, twice: bool = False, timeout_s: float = 180.0) -> Interrupted:
    """One drill: a short simulated test in ``out``, SIGINT at a random moment of ``phase`` (and
    with ``twice`` a second one once the safe stop has begun)."""
    offset, speed = rng.uniform(0.0, REACH_S[phase]), SPEED[phase]
    proc = subprocess.Popen([sys.executable, "-m", "rig_daq", "run", "--sim", "--wheel", "dual-steel",
                             "--power", "2500", "--out", str(out), "--quiet", "--json", "--speed", f"{speed:g}",
                             *SHORT], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + timeout_s
        if _wait(proc, deadline, lambda: _phase(out) == phase):
            start = _last_t_s(out) or 0.0
            if _wait(proc, deadline, lambda: offset == 0.0 or (_last_t_s(out) or 0.0) >= start + offset):
                os.killpg(proc.pid, signal.SIGINT)
                if twice and _wait(proc, deadline, lambda: _phase(out) == "stopping"):
                    os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=timeout_s)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    events = pd.read_csv(next(out.glob("*/events.csv")))
    messages, kinds = events["message"].tolist(), events["kind"].tolist()
    if "abort: operator interrupt" not in messages:
        return Interrupted(phase, None, None, proc.returncode, [], err)
    k = messages.index("abort: operator interrupt")
    hit = next((m for m, kind in zip(messages[k::-1], kinds[k::-1], strict=True) if kind == "phase"), None)
    return Interrupted(phase, hit, float(events["t_s"].iloc[k]), proc.returncode, messages[k:], err)

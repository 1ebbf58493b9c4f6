"""Fault drills: a named simulator fault at a test time, `KIND@WHEN`, for `rig-daq run --sim --fault`
and `POST /runs` with `faults` on a service that runs the simulator (fired by
`rig_daq.rig.simulated.DrillSchedule`).

WHEN is test time (`5h`, `90m`, `30s`) or relative to the start of a phase (`braking+5m`,
`free-roll`). A drill fires once, when its time comes, and is written to events.csv.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from .faults import drills_of


def _declared() -> dict[str, tuple[str, str, tuple, tuple[str, ...]]]:
    """The faults' declarations (plc_sim.faults) on the scan loop's rig and on the servers."""
    from .rig import SimulatedRig
    from .servers import Servers

    return drills_of(SimulatedRig, Servers)


# KIND: (what happens at the rig, how the simulator makes it happen); and the recorded columns it spoils
DRILLS: dict[str, tuple[str, Callable[[Any], None]]] = {
    kind: (what, lambda sim, name=name, args=args: getattr(sim, name)(*args))
    for kind, (what, name, args, _) in _declared().items()}
SPOILS = {kind: spoils for kind, (_, _, _, spoils) in _declared().items()}
PHASES = ("checks", "loading", "spin-up", "free-roll", "braking")
_UNIT_S = {"h": 3600.0, "m": 60.0, "min": 60.0, "s": 1.0}
_WHEN = re.compile(r"^(?:(?P<phase>[a-z-]+?)(?:\+(?P<after>[\d.]+)(?P<after_unit>h|min|m|s))?"
                   r"|(?P<at>[\d.]+)(?P<at_unit>h|min|m|s))$")


class DrillError(ValueError):
    """A drill that cannot be understood; the message lists what can."""


def drill_help() -> str:
    return "\n".join(f"  {kind:<18} {what}" for kind, (what, _) in DRILLS.items())


@dataclass(frozen=True)
class Drill:
    kind: str
    phase: str | None       # None: `offset_s` is test time
    offset_s: float
    spec: str

    @property
    def what(self) -> str:
        return DRILLS[self.kind][0]

    def due(self, phase: str, phase_started_s: float, t_s: float) -> bool:
        if self.phase is None:
            return t_s >= self.offset_s - 1e-9
        return phase == self.phase and t_s - phase_started_s >= self.offset_s - 1e-9


def parse_drill(spec: str) -> Drill:
    """``KIND@WHEN`` → Drill; DrillError naming the kinds or the time forms otherwise."""
    kind, at, when = spec.strip().partition("@")
    if kind not in DRILLS:
        raise DrillError(f"unknown fault {kind!r} in {spec!r}; the faults are:\n{drill_help()}")
    match = _WHEN.match(when.strip()) if at else None
    if match is None or (match["phase"] and match["phase"] not in PHASES):
        raise DrillError(f"bad time in {spec!r}: give KIND@WHEN with WHEN a test time (5h, 90m, 30s) or a "
                         f"phase, optionally + a time ({', '.join(PHASES)}; e.g. braking+5m)")
    if match["phase"]:
        offset = float(match["after"]) * _UNIT_S[match["after_unit"]] if match["after"] else 0.0
        return Drill(kind, match["phase"], offset, spec.strip())
    return Drill(kind, None, float(match["at"]) * _UNIT_S[match["at_unit"]], spec.strip())


def parse_drills(specs: Iterable[str], free_roll_h: float | None = None, braking_h: float | None = None) -> list[Drill]:
    """Every spec parsed; a drill timed after the end of its phase (when the durations are given) is refused."""
    drills = [parse_drill(s) for s in specs]
    lengths = {"free-roll": free_roll_h, "braking": braking_h}
    for d in drills:
        length = lengths.get(d.phase or "")
        if length is not None and d.offset_s >= length * 3600:
            raise DrillError(f"fault {d.spec!r} comes after the end of {d.phase} ({length:g} h): it would never fire")
    return drills

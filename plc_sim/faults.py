"""The simulated rig's faults, declared once: each is a method of the part of the simulator that
makes it (the scan loop's `SimulatedRig`, or the S7/Modbus `Servers`), marked `@remote` when
another process may call it and `@drill(KIND, what, *args)` when it is a fault drill. The drill
list (plc_sim.drills.DRILLS) and the calls each simulator process answers are read from the marks,
so a new fault is one method with its mark.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])


@dataclass(frozen=True)
class DrillMark:
    kind: str            # KIND in KIND@WHEN
    what: str            # what happens at the rig, in words
    args: tuple = ()     # what the drill passes to the method
    spoils: tuple[str, ...] = ()   # the run folder's columns whose values are wrong once it fired (the fit's word)


def remote(method: F) -> F:
    """Another process may call this (plc_sim.child.answer) on the simulator's handle."""
    method.__remote__ = True
    return method


def drill(kind: str, what: str, *args: Any, spoils: tuple[str, ...] = ()) -> Callable[[F], F]:
    """A fault drill (`--fault KIND@WHEN`) that calls this method with ``args``; a remote call too.
    ``spoils``: the recorded columns it makes wrong (a frozen or shifted reading), not merely missing."""
    def mark(method: F) -> F:
        method.__drills__ = (*getattr(method, "__drills__", ()), DrillMark(kind, what, args, spoils))
        return remote(method)
    return mark


def remote_calls(cls: type) -> frozenset[str]:
    """The names of ``cls``'s methods marked remote (or drill)."""
    return frozenset(name for name in dir(cls) if getattr(getattr(cls, name, None), "__remote__", False))


def drills_of(*classes: type) -> dict[str, tuple[str, str, tuple, tuple[str, ...]]]:
    """KIND: (what, method name, args, spoils) for every drill the classes declare, in declaration order."""
    found: dict[str, tuple[str, str, tuple, tuple[str, ...]]] = {}
    for cls in classes:
        for name, member in vars(cls).items():
            for mark in getattr(member, "__drills__", ()):
                if mark.kind in found:
                    raise ValueError(f"drill {mark.kind!r} is declared twice ({found[mark.kind][1]}, {name})")
                found[mark.kind] = (mark.what, name, mark.args, mark.spoils)
    return found


@dataclass
class RigFaults:
    """The faults the scan loop's rig has now (taken back by `SimulatedRig.rest`)."""

    thermocouple_open: frozenset[str] = frozenset()
    thermocouple_frozen: dict[str, float] | None = None
    thermocouple_offset_c: dict[str, float] | None = None
    camera_stopped: bool = False
    camera_corrupt: bool = False

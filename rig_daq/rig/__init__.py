"""The rig a test runs on, chosen by name in one place: the lab's (`lab`) or the simulator (`sim`).

In the manner of python-can's interfaces: a table maps a name to its module and class, imported
only when chosen, so the lab's path never loads the simulator. Both implement `Rig`:
``faults`` checks the fault drills asked for (the lab rig has none), ``open`` connects the drivers
and yields a `Session` — the devices, the run.json keys saying where the data comes from, and the
hooks the test calls every second.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass, field
from typing import Any, Protocol

from rig_daq.acquisition import RigIO
from rig_daq.config import ProtocolConfig, RigConfig
from rig_daq.protocol.request import Limits, RequestError, TestRequest, validate

RIGS = {"lab": ("rig_daq.rig.lab", "LabRig"), "sim": ("rig_daq.rig.simulated", "SimRig")}


@dataclass
class Session:
    """An open rig for one test."""

    io: RigIO
    meta: dict[str, Any]                              # run.json keys: source, clock, config / simulator, drills
    hooks: list[Callable[[Any], None]] = field(default_factory=list)


class Rig(Protocol):
    config: RigConfig

    def faults(self, specs: Sequence[str], request: TestRequest) -> list[Any]:
        """The drills asked for, parsed; RequestError when they cannot run here."""
        ...

    def open(self, request: TestRequest, drills: Sequence[Any] = ()) -> AbstractContextManager[Session]:
        ...


def make_rig(kind: str, config: RigConfig, **options: Any) -> Rig:
    """The rig named ``kind`` (``lab`` or ``sim``); ``options`` are its own (sim: speed, dof, seed, ambient_c)."""
    if kind not in RIGS:
        raise ValueError(f"unknown rig {kind!r}; choose from {', '.join(RIGS)}")
    module, name = RIGS[kind]
    return getattr(importlib.import_module(module), name)(config, **options)


def checked(rig: Rig, request: TestRequest, faults: Sequence[str],
            protocol: ProtocolConfig) -> tuple[TestRequest, Limits, list[Any]]:
    """The request filled in, its limits and its drills; one RequestError naming every problem by
    field, the request's and the drills' together. Drills are timed against the request's phases,
    or the protocol's for a phase length that is itself wrong."""
    fields: dict[str, str] = {}
    messages: list[str] = []
    try:
        filled, limits = validate(request, protocol)
    except RequestError as exc:
        fields.update(exc.fields)
        messages.append(str(exc))
        lengths = {name: getattr(protocol, name) if name in exc.fields or getattr(request, name) is None
                   else getattr(request, name) for name in ("free_roll_h", "braking_h")}
        filled, limits = TestRequest(request.wheel, 1.0, **lengths), None
    try:
        drills = rig.faults(list(faults), filled)
    except RequestError as exc:
        fields.update(exc.fields)
        messages.append(str(exc))
    if messages:
        raise RequestError("; ".join(messages), fields)
    assert limits is not None
    return filled, limits, drills


def fault_help() -> str:
    """The simulator's fault drills in words (loads the simulated rig: for --help only)."""
    return importlib.import_module(RIGS["sim"][0]).drill_help()

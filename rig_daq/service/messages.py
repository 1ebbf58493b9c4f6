"""What the service and its test process (rig_daq.service.worker) say to each other, defined once:
each message a small class, pickled over the socket pair, read with `match`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rig_daq.protocol.request import TestRequest
from rig_daq.schema import Limits, Person


# -- the service to the worker ------------------------------------------------------------------
@dataclass(frozen=True)
class OpenRig:
    """The first message: the rig the worker makes (rig_daq.rig.make_rig's arguments)."""

    kind: str
    config: Any
    options: dict[str, Any]
    temp: str | None = None   # the worker's temporary folder, the service's: removed as the worker ends


@dataclass(frozen=True)
class RunTest:
    request: TestRequest
    faults: list[str]
    data_dir: str
    store: Path | None
    started_by: Person | None
    plan: dict | None = None   # run.json's plan key: the test plan's cell this test is


@dataclass(frozen=True)
class Go:
    """The rig opened in time: start the test."""


@dataclass(frozen=True)
class Cancel:
    """The service gave up waiting for the rig: close it, start nothing."""


@dataclass(frozen=True)
class StopTest:
    reason: str
    by: Person | None = None


# -- the worker to the service ------------------------------------------------------------------
@dataclass(frozen=True)
class Ready:
    """The worker made its rig and waits for a test."""


@dataclass(frozen=True)
class Items:
    """The test's items since the last batch, encoded for the streams, and its latest status."""

    text: bytes
    items: list[tuple[str, dict[str, Any]]]
    status: dict[str, Any] | None


@dataclass(frozen=True)
class Opened:
    """The rig opened: shall the test start (Go) or not (Cancel)?"""


@dataclass(frozen=True)
class Started:
    meta: dict[str, Any]
    limits: Limits
    path: str
    status: dict[str, Any]


@dataclass(frozen=True)
class Done:
    status: dict[str, Any]


@dataclass(frozen=True)
class Cancelled:
    """Nothing was started."""


@dataclass(frozen=True)
class Failed:
    error: Exception
    began: bool

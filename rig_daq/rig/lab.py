"""The lab's rig: the drivers named in rig.toml, on the real clock."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from rig_daq.acquisition import connect_rig
from rig_daq.config import RigConfig
from rig_daq.protocol.request import RequestError, TestRequest

from . import Session


class LabRig:
    def __init__(self, config: RigConfig, config_path: str | None = None) -> None:
        self.config, self.config_path = config, config_path

    def faults(self, specs: Sequence[str], request: TestRequest) -> list[Any]:
        if specs:
            raise RequestError("fault drills need the simulator (rig-daq serve --sim, rig-daq run --sim); this "
                               "service runs the rig", {"faults": "only the simulator takes fault drills"})
        return []

    @contextmanager
    def open(self, request: TestRequest, drills: Sequence[Any] = ()) -> Iterator[Session]:
        io = connect_rig(self.config)
        try:
            meta: dict[str, Any] = {"source": "rig", "clock": "real"}
            if self.config_path is not None:
                meta["config"] = self.config_path
            yield Session(io, meta)
        finally:
            io.close()

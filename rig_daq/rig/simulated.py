"""The simulated rig: plc_sim on loopback with the lab's drivers pointed at it, and its fault drills.

The one place the product imports the simulator (tests/test_layering.py holds it to that).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from plc_sim.drills import DRILLS, SPOILS, Drill, DrillError, drill_help, parse_drills
from plc_sim.harness import simulator
from rig_daq.acquisition import RigIO, connect_rig
from rig_daq.config import RigConfig
from rig_daq.protocol.request import RequestError, TestRequest
from rig_daq.thermal import DEFAULT_AMBIENT_C

from . import Session

__all__ = ["DrillSchedule", "SimRig", "drill_help", "simulated_rig"]


@contextmanager
def simulated_rig(base: RigConfig | None = None, speed: float | None = None, process: bool = False,
                  **options: Any) -> Iterator[RigIO]:
    """The simulator and the drivers connected to it (``options``: plc_sim.rig.SimOptions fields).

    ``io.simulator`` is the simulator's handle: plc_sim.process.RemoteRig with ``process``, else
    the SimulatedRig itself (faults and snapshot())."""
    base = base or RigConfig()
    with simulator(base, speed, process, **options) as sim:
        wires = {f.name: getattr(sim.wires, f.name) for f in dataclasses.fields(sim.wires)}
        config = dataclasses.replace(base, **wires,
                                     protocol=dataclasses.replace(base.protocol, thermocouple_source="can"))
        io = connect_rig(config, sim.clock)
        io.simulator = sim.rig
        try:
            sim.start()
            yield io
        finally:
            io.close()


class DrillSchedule:
    """A hook for AlpineTest: fires each drill on the simulator when it is due."""

    def __init__(self, drills: Iterable[Drill], simulator: Any) -> None:
        self.pending = list(drills)
        self.simulator = simulator
        self.fired: list[dict[str, Any]] = []

    def __call__(self, test: Any) -> None:
        if not self.pending or test.stopping:
            return
        for drill in [d for d in self.pending if d.due(test.phase.value, test.phase_started, test.t)]:
            self.pending.remove(drill)
            test.folder.event(test.t, "drill", f"fault drill {drill.spec}: {drill.what}")
            DRILLS[drill.kind][1](self.simulator)
            self.fired.append({"fault": drill.spec, "t_s": round(test.t, 1), "spoils": list(SPOILS[drill.kind])})
            test.folder.save(drills_fired=list(self.fired))


class SimRig:
    """plc_sim in processes of its own (the test uses both cores), or in this one (``process=False``)."""

    def __init__(self, config: RigConfig, speed: float | None = None, process: bool = True, dof: int = 4,
                 seed: int = 0, ambient_c: float | None = None, plant: str = "lumped", nominal: bool = False) -> None:
        """``plant``: the simulator's thermal physics (plc_sim.plant: "lumped", the default, or "physical");
        ``nominal``: the physical plant's lab without drift or day-to-day variation."""
        from plc_sim.plant import PLANTS, check_ambient, check_seed

        check_seed(seed)
        if ambient_c is not None:
            check_ambient(ambient_c)   # before a folder or a process: the one word, not a scan loop's traceback
        if plant not in PLANTS:
            raise ValueError(f"unknown plant {plant!r}: choose from {', '.join(PLANTS)}")
        if plant == "physical" and dof != 4:
            raise ValueError("--dof chooses the lumped plant's model; the physical plant has bodies of its own")
        self.config, self.speed, self.process = config, speed, process
        self.options = {"dof": dof, "seed": seed, "ambient_c": DEFAULT_AMBIENT_C if ambient_c is None else ambient_c,
                        "plant": plant, "nominal": nominal}

    def faults(self, specs: Sequence[str], request: TestRequest) -> list[Drill]:
        try:
            return parse_drills(specs, request.free_roll_h, request.braking_h)
        except DrillError as exc:
            raise RequestError(str(exc), {"faults": str(exc)}) from None

    @contextmanager
    def open(self, request: TestRequest, drills: Sequence[Drill] = ()) -> Iterator[Session]:
        options = {"wheel": request.wheel, **self.options}
        with simulated_rig(self.config, speed=self.speed, process=self.process, **options) as io:
            meta = {"source": "simulated", "clock": "simulated", "plant": options["plant"],
                    "simulator": {**options, "speed": self.speed, "processes": self.process},
                    "drills": [d.spec for d in drills]}
            yield Session(io, meta, [DrillSchedule(drills, io.simulator)] if drills else [])

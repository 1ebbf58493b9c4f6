"""What a logic analyser on the rig's wires would record, stamped on the machine's monotonic
clock (CLOCK_MONOTONIC: one time for every process): the thermocouple frames put on the CAN bus,
the camera exports as they land, the PLC's alarm bits as a scan sets them (the scan loop), and
every S7 write to the command block as the PLC takes it (the servers). bench/reaction.py and
bench/realtime.py read it back through `SimulatedRig.wire_log` and `Servers.command_log`.
"""

from __future__ import annotations

import time
from collections import deque
from typing import Any

KEEP = 4096   # entries of each kind: minutes of frames at 10 Hz


class WireLog:
    def __init__(self) -> None:
        self.frames: deque[tuple[float, float, list[tuple[int, bytes]]]] = deque(maxlen=KEEP)
        self.exports: deque[tuple[float, float, str, dict[str, float]]] = deque(maxlen=KEEP)
        self.alarms: deque[tuple[float, float, str]] = deque(maxlen=KEEP)
        self._bits: dict[str, bool] = {}

    def frame(self, sim_t: float, frames: list[tuple[int, bytes]]) -> None:
        """The frames of one 10 Hz sample as they went on the bus: (CAN id, data bytes)."""
        self.frames.append((time.monotonic(), sim_t, frames))

    def export(self, sim_t: float, name: str, targets: dict[str, float]) -> None:
        self.exports.append((time.monotonic(), sim_t, name, targets))

    def bits(self, sim_t: float, bits: dict[str, bool]) -> None:
        """The PLC's alarm bits after a scan: each rising edge is logged."""
        for name, on in bits.items():
            if on and not self._bits.get(name, False):
                self.alarms.append((time.monotonic(), sim_t, name))
        self._bits = bits

    def since(self, mono_s: float = 0.0) -> dict[str, list[Any]]:
        return {kind: [e for e in entries if e[0] >= mono_s]
                for kind, entries in (("frames", self.frames), ("exports", self.exports), ("alarms", self.alarms))}


class CommandLog:
    """Each S7 write to the command block (DB11) as the server takes it: (monotonic s, the block's
    bytes after the write), fed by python-snap7's server events."""

    def __init__(self) -> None:
        self.writes: deque[tuple[float, bytes]] = deque(maxlen=KEEP)

    def since(self, mono_s: float = 0.0) -> list[tuple[float, bytes]]:
        return [w for w in self.writes if w[0] >= mono_s]

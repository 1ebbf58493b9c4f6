"""Simulated time paced on the machine's monotonic clock, at a factor that can change mid-run.

The real-time simulator (plc_sim.process with ``realtime``) and the service's `PacedClock` read
one anchor — (monotonic s, simulated s, factor) — from the simulator's shared memory, so both
sides see the same time: at ×1 a scan happens when the wall clock says so, as on the real rig,
and the frames' and commands' monotonic stamps are what a logic analyser on the wires would see.
A seqlock (a counter, odd while the anchor is written) keeps a reader from a half-written one.
"""

from __future__ import annotations

import time

SLOTS = 4   # doubles: sequence, anchor monotonic s, anchor simulated s, factor


class Pace:
    """The anchor in four shared doubles (``cells``: a memoryview cast to "d")."""

    def __init__(self, cells: memoryview) -> None:
        if len(cells) != SLOTS:
            raise ValueError(f"a pace needs {SLOTS} doubles, got {len(cells)}")
        self.cells = cells

    def anchor(self) -> tuple[float, float, float]:
        cells = self.cells
        while True:
            seq = cells[0]
            mono, sim, factor = cells[1], cells[2], cells[3]
            if seq == cells[0] and int(seq) % 2 == 0:
                return mono, sim, factor

    @property
    def factor(self) -> float:
        return self.anchor()[2]

    def sim_at(self, mono_s: float) -> float:
        mono, sim, factor = self.anchor()
        return sim + (mono_s - mono) * factor

    def mono_at(self, sim_s: float) -> float:
        mono, sim, factor = self.anchor()
        return mono + (sim_s - sim) / factor

    def now(self) -> float:
        return self.sim_at(time.monotonic())

    def set(self, factor: float, sim_s: float | None = None) -> None:
        """From now on, ``factor`` simulated seconds per second; ``sim_s``: restart the count there."""
        if not factor > 0:
            raise ValueError(f"the pace must be > 0 times real time, got {factor}")
        mono = time.monotonic()
        sim = self.sim_at(mono) if sim_s is None else sim_s
        cells = self.cells
        cells[0] += 1   # odd: being written (one writer: the service's process)
        cells[1], cells[2], cells[3] = mono, sim, factor
        cells[0] += 1


class PacedClock:
    """The service's clock on a real-time simulator: simulated seconds at the shared pace.
    ``sleep`` waits on the monotonic clock, in steps short enough to follow a change of pace."""

    stamps_frames = False   # frames are taken when they arrive, as from a real bus

    def __init__(self, pace: Pace) -> None:
        self.pace = pace

    def now(self) -> float:
        return self.pace.now()

    def sleep(self, dt_s: float) -> None:
        end = self.now() + dt_s
        while (left := end - self.now()) > 0:
            time.sleep(min(left / self.pace.factor, 0.05))

"""Clocks that drive the simulated rig: lockstep (CI) and scaled real time (demos)."""

from __future__ import annotations

import threading
import time

from .rig import SimulatedRig


class SimClock:
    """Lockstep: sleep(dt) advances the simulator by dt and returns at once."""

    def __init__(self, rig: SimulatedRig) -> None:
        self.rig = rig

    def now(self) -> float:
        return self.rig.t_s

    def sleep(self, dt_s: float) -> None:
        if dt_s > 0:
            self.rig.advance(dt_s)


class ScaledClock:
    """The simulator runs on its own thread at ``speed`` × real time; sleep waits real time."""

    def __init__(self, rig: SimulatedRig, speed: float = 1.0) -> None:
        if speed <= 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.rig = rig
        self.speed = speed
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sim-clock", daemon=True)

    def start(self) -> ScaledClock:
        self._thread.start()
        return self

    def _run(self) -> None:
        start_real, start_sim = time.monotonic(), self.rig.t_s
        while not self._stop.is_set():
            due = start_sim + (time.monotonic() - start_real) * self.speed
            if due > self.rig.t_s:
                self.rig.advance(due - self.rig.t_s)
            self._stop.wait(max(self.rig.scan_s / self.speed, 0.001))

    def now(self) -> float:
        return self.rig.t_s

    def sleep(self, dt_s: float) -> None:
        if dt_s > 0:
            time.sleep(dt_s / self.speed)

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5)


class PacedSimClock(SimClock):
    """Lockstep, but no faster than ``speed`` × real time: every sample still happens (a service
    that cannot keep up slows the simulation instead of skipping samples)."""

    def __init__(self, rig: SimulatedRig, speed: float) -> None:
        super().__init__(rig)
        if speed <= 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.speed = speed
        self._real0, self._sim0 = time.monotonic(), rig.t_s

    def sleep(self, dt_s: float) -> None:
        super().sleep(dt_s)
        ahead = (self.rig.t_s - self._sim0) / self.speed - (time.monotonic() - self._real0)
        if ahead > 0:
            time.sleep(ahead)

"""The parent's handle on the simulator's processes (`RemoteRig`: the scan loop, plc_sim.scan_loop,
and the S7/Modbus servers, plc_sim.servers) and the service's clock on it (`ProcessSimClock`)."""

from __future__ import annotations

import os
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from drivers.config import WireConfig

from . import servers
from .child import Child, SimulatorGone
from .plant import constants
from .rig import SIM_CALLS, SimOptions
from .scan_loop import pin
from .shared import SharedMemory

__all__ = ["ProcessSimClock", "RemoteRig", "SimulatorGone"]


def _cpus(pin: bool) -> tuple[int | None, int | None]:
    """(the service's and the servers' CPU, the scan loop's CPU), or Nones when not pinning.

    On two cores, the servers only run while the service waits for their answer, so they share
    its core, and the scan loop has the other to itself: that keeps every wake-up on a free core.
    """
    if not pin or not hasattr(os, "sched_setaffinity"):
        return None, None
    cpus = sorted(os.sched_getaffinity(0))
    return (cpus[0], cpus[-1]) if len(cpus) >= 2 else (None, None)


class RemoteRig:
    """The parent's handle on the simulator processes: start, fault injection, state, stop."""

    def __init__(self, config: WireConfig, options: SimOptions, lead_s: float = 0.8, sync_s: float = 1.0,
                 pin_cpus: bool = True, realtime: float | None = None) -> None:
        """``pin_cpus``: put the calling thread (the one that runs the test) and the servers on
        one CPU and the scan loop on another (Linux, two CPUs or more); undone by close().
        ``realtime``: keep that pace (× real time, changeable through ``pace``) instead of the
        service's clock."""
        if options.can_interface != "socketcand":
            raise ValueError("the simulator processes serve CAN over socketcand (can_interface='socketcand')")
        watchdog_s = constants()["plc_defaults"]["watchdog_timeout_s"]
        if not 0 < lead_s <= sync_s or lead_s + sync_s >= watchdog_s:
            # heartbeats reach the scan loop up to a lead late: two of them can land sync + lead apart
            raise ValueError(f"need 0 < lead_s <= sync_s and lead_s + sync_s < the PLC watchdog's {watchdog_s:g} s, "
                             f"got lead_s={lead_s}, sync_s={sync_s}")
        self.options = replace(options, can_sim_timestamps=True, wire_log=options.wire_log or realtime is not None)
        self.lead_s, self.sync_s = lead_s, sync_s
        handle, name = tempfile.mkstemp(prefix="plc-sim-", dir="/dev/shm" if os.path.isdir("/dev/shm") else None)
        os.close(handle)
        self._memory_path = Path(name)
        self._memory = SharedMemory.create(self._memory_path)
        self.times = self._memory.clocks   # [service clock, scan loop clock, scan loop asleep until woken]
        self.pace = self._memory.pace
        self.realtime = realtime is not None
        if realtime is not None:
            self.pace.set(realtime, sim_s=0.0)
        self._servers: Child | None = None
        self._sim: Child | None = None
        service_cpu, scan_cpu = _cpus(pin_cpus)
        self._affinity = os.sched_getaffinity(0) if service_cpu is not None else None
        try:
            self._servers = Child("plc_sim.servers", self._memory_path, (config, service_cpu),
                                  "simulator's S7/Modbus servers")
            self._sim = Child("plc_sim.scan_loop", self._memory_path, (config, self.options, lead_s, sync_s, scan_cpu,
                                                                    self.realtime),
                              "simulator's scan loop")
            pin(service_cpu)
        except BaseException:
            self.close()
            raise
        finally:   # every process has the file mapped now: nothing is left behind, even after a kill
            self._memory_path.unlink(missing_ok=True)
        self.scan_s = self._sim.started

    def call(self, name: str, *args: Any, timeout_s: float = 10.0) -> Any:
        if name in servers.CALLS and self._servers is not None:
            return self._servers.call(name, *args, timeout_s=timeout_s)
        if name in SIM_CALLS and self._sim is not None:
            return self._sim.call(name, *args, timeout_s=timeout_s)
        raise AttributeError(f"the simulator processes offer no {name!r}")

    def __getattr__(self, name: str) -> Any:
        if name in SIM_CALLS or name in servers.CALLS:
            return lambda *args: self.call(name, *args)
        raise AttributeError(name)

    def rest(self) -> None:
        """Between two tests: both processes' faults taken back, the rig cooled to ambient, at rest."""
        self.call("rest")                                  # the servers (their answer first)
        assert self._sim is not None
        self._sim.call("rest")

    def run(self, client_timeout_s: float = 5.0) -> None:
        """Let simulated time pass once the service's CAN reader is connected."""
        assert self._sim is not None
        if self.realtime:   # simulated time starts now, not when the processes were spawned
            self.pace.set(self.pace.factor, sim_s=self.times[1])
        self._sim.conn.send(("run", (client_timeout_s,)))
        self._sim.reply("waiting for the CAN client", client_timeout_s + 5.0)
        if self.realtime:   # on time before the service reads: its first read finds frames, as on a running rig
            self._on_time(client_timeout_s)

    def _on_time(self, timeout_s: float) -> None:
        end = time.monotonic() + timeout_s
        while self.times[1] < max(self.scan_s, self.pace.now() - 2 * self.scan_s):
            if time.monotonic() > end or not self.alive():
                raise SimulatorGone(f"the real-time simulator is not keeping its pace (at t={self.times[1]:.1f} s, "
                                    f"the clock at {self.pace.now():.1f} s)")
            time.sleep(0.001)

    def wake(self) -> None:
        """Wake the scan loop where it sleeps until the service's clock moves (plc_sim.lockstep)."""
        self.times[2] = 0.0
        if self._sim is not None:
            try:
                self._sim.conn.send(("wake", ()))
            except OSError:   # it has ended: the clock's wait for it says so (SimulatorGone)
                pass

    @property
    def t_s(self) -> float:
        return self.times[1]

    def pids(self) -> dict[str, int]:
        """The processes' ids: "scan loop" and "servers"."""
        return {name: child.process.pid for name, child in (("scan loop", self._sim), ("servers", self._servers))
                if child is not None}

    def alive(self) -> bool:
        return all(c is not None and c.alive() for c in (self._sim, self._servers))

    def close(self) -> None:
        for child in (self._sim, self._servers):
            if child is not None:
                child.close()
        if self._affinity is not None:
            os.sched_setaffinity(0, self._affinity)
            self._affinity = None
        self._memory.close()

    def __enter__(self) -> RemoteRig:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ProcessSimClock:
    """The service's clock on a RemoteRig: sleep(dt) moves it on and waits until the scan loop
    has reached it (normally it is there already: it runs up to the lead ahead). ``speed`` caps
    the pace at that many times real time, as PacedSimClock does in-process."""

    stamps_frames = True   # CAN frames carry this clock's time (the simulator's)

    def __init__(self, rig: RemoteRig, speed: float | None = None) -> None:
        if speed is not None and speed <= 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.rig = rig
        self.speed = speed
        self._t = 0.0
        self._real0 = time.monotonic()

    def now(self) -> float:
        return self._t

    def sleep(self, dt_s: float) -> None:
        if dt_s <= 0:
            return
        self._t += dt_s
        times, target = self.rig.times, self._t - 1e-9
        times[0] = self._t
        if times[2]:   # the scan loop sleeps until woken: the clock stood still (a stall, a test's end)
            self.rig.wake()
        spins = 0
        while times[1] < target:
            spins += 1
            if spins % 2048 == 0 and not self.rig.alive():
                raise SimulatorGone(f"the simulator stopped at t={times[1]:.1f} s")
            os.sched_yield()
        if self.speed is not None:
            ahead = self._t / self.speed - (time.monotonic() - self._real0)
            if ahead > 0:
                time.sleep(ahead)

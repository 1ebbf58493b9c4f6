"""The scan loop's process: `python -m plc_sim.scan_loop FD MEMORY` (started by plc_sim.remote).

It runs the soft PLC, the plant, the CAN frames over socketcand and the camera exports
(`SimulatedRig` on the PLC memory the servers' process serves), in step with the service's clock
(plc_sim.lockstep) or at a pace of the wall clock (``realtime``), and answers the remote calls the
rig declares (plc_sim.faults)."""

from __future__ import annotations

import ctypes
import gc
import math
import os
import select
import time
from multiprocessing.connection import Connection
from pathlib import Path

from .child import answer, connection_from_argv
from .lockstep import NAP_S, STILL_NAPS, may_scan, paced_step, scans_ahead, sleep_until_woken, sync_point
from .rig import SIM_CALLS, SimulatedRig
from .shared import SharedMemory

PR_SET_TIMERSLACK = 29


def _precise_waits() -> None:
    """Linux: 1 µs timer slack, so the scan loop's short waits for the service are short."""
    try:
        ctypes.CDLL(None).prctl(PR_SET_TIMERSLACK, 1000, 0, 0, 0)
    except (OSError, AttributeError):
        pass


def pin(cpu: int | None) -> None:
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})   # before any thread starts: they inherit it


def main(conn: Connection, memory_path: Path) -> None:
    """The scan loop on the parent's connection, over the PLC memory at ``memory_path``."""
    config, options, lead_s, sync_s, cpu, realtime = conn.recv()
    pin(cpu)
    _precise_waits()
    memory = SharedMemory(memory_path)
    times = memory.clocks   # [service clock, scan loop clock, asleep until woken]
    try:
        rig = SimulatedRig(config, options, memory=memory)
    except Exception as exc:  # reported to the parent, which raises it there
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    conn.send(("ok", rig.scan_s))
    gc.freeze()   # what was made so far lives to the end: a full collection no longer walks it (65 ms, ×30)
    if realtime:   # the watchdog counts real seconds, as a PLC does: at ×50 a service a few ms late is no fault
        rig.plc.watchdog_clock = time.monotonic
    running = False
    still_at, naps = -math.inf, 0   # the service's clock as last seen, and the naps it has stood there
    # the requests' pipe looked at with one poll object: Connection.poll() builds a selector each
    # time, ~5 µs of every turn of this loop (a hang-up counts too: recv() then says EOF)
    requests = select.poll()
    requests.register(conn.fileno(), select.POLLIN)
    try:
        while True:
            if requests.poll(0):
                try:
                    request, args = conn.recv()
                except EOFError:   # the service is gone: stop (its PLC connection went with it)
                    break
                if request == "wake":   # the service's clock moved while this loop slept (sleep_until_woken)
                    continue
                if request == "close":
                    break
                if request == "run":
                    running = rig.can_bus.wait_for_clients(1, timeout_s=args[0])
                    conn.send(("ok", running) if running else ("error", "no CAN client connected to the simulator"))
                else:
                    answer(conn, rig, SIM_CALLS, request, args)
                continue
            if realtime:
                if running:
                    paced_step(rig, memory.pace)
                    times[1] = rig.t_s
                else:
                    time.sleep(1e-3)
                continue
            service_t = times[0]
            rig.plc.publish(sync_point(service_t, sync_s))
            if running and rig.t_s < service_t + lead_s - 1e-9 and may_scan(rig, service_t):
                scans_ahead(rig, times, lead_s, sync_s)
            elif service_t != still_at:   # lead used up (or not started): wait for the service
                still_at, naps = service_t, 0
                time.sleep(NAP_S)
            elif naps < STILL_NAPS:
                naps += 1
                time.sleep(NAP_S)
            else:
                sleep_until_woken(times, requests)
    finally:
        rig.close()
        memory.close()
        conn.close()


if __name__ == "__main__":
    main(*connection_from_argv())

"""The simulated rig in processes of its own, kept in step with the service's clock: the handle and
the clock in plc_sim.remote, the scan loop's process in plc_sim.scan_loop, its scheduling in
plc_sim.lockstep, the servers' process in plc_sim.servers.

Three processes share the cores: the service; the scan loop (PLC scans, plant, CAN frames over
socketcand, camera exports: plc_sim.scan_loop); the S7 and Modbus servers (plc_sim.servers) on
the PLC memory both children map (plc_sim.shared) — next to a busy scan loop, server threads
wait ~0.5 ms per request for the GIL. Two times in shared memory keep them in step: the scan
loop runs at most `lead_s` ahead of the service's clock, whose `sleep` waits for the scan loop.
Reads stay exact: CAN frames carry simulated time, and DB12 shows no scan past the next whole
`sync_s` of the service's clock. Writes reach the PLC up to the lead late, as over a network.

With ``realtime`` the scan loop instead keeps the pace of plc_sim.pace (×1: each scan when the
wall clock says so, as on the rig), and the service's clock is a `PacedClock` on the same
anchor; the pace can change mid-run (bench/reaction.py brakes at ×1 after a fast start).
"""

from __future__ import annotations

from .child import SimulatorGone
from .remote import ProcessSimClock, RemoteRig

__all__ = ["ProcessSimClock", "RemoteRig", "SimulatorGone"]

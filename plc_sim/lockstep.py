"""The lockstep scheduling of the scan loop against the service's clock: which scan may run now,
how far ahead of the service the scan loop may run, and the paced step of the real-time simulator.
(plc_sim.process says why; plc_sim.scan_loop runs these in its process.)"""

from __future__ import annotations

import math
import select
import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .pace import Pace
    from .rig import SimulatedRig

SCANS_PER_WRITE = 4   # scans whose CAN frames the scan loop sends in one write while ahead
NAP_S = 2e-4          # the scan loop's wait for the service: it needs ~3 ms for the lead's 8 ticks
STILL_NAPS = 100      # naps (~25 ms) of a clock standing still before the scan loop sleeps until woken
WOKEN_WITHIN_MS = 20  # the longest such sleep: what a wake-up lost to a race could cost the service


def sync_point(service_t: float, sync_s: float) -> float:
    """The first whole sync period at or after the service's clock: DB12 shows no later scan."""
    return math.ceil(service_t / sync_s - 1e-9) * sync_s


def paced_step(rig: SimulatedRig, pace: Pace) -> None:
    """One scan once the paced clock has reached its end, else a short wait (≤ 2 ms, so that
    requests and a change of pace are seen at once)."""
    end = rig.t_s + rig.scan_s
    wait = pace.mono_at(end) - time.monotonic()
    if wait <= 0:
        rig.advance(rig.scan_s)
    else:
        time.sleep(min(wait, 0.002))


def may_scan(rig: SimulatedRig, service_t: float) -> bool:
    """Whether the next scan may run now: any the service waits for; one ahead of it only if it
    writes no camera export. An export is in the folder when the service's clock reaches its
    capture time, as on the rig, never up to a lead early (the service would log it early)."""
    return rig.t_s < service_t - 1e-9 or rig.t_s + rig.scan_s < rig.next_export_s - 1e-9


def scans_ahead(rig: SimulatedRig, times: memoryview, lead_s: float, sync_s: float) -> None:
    """A scan, and more while the service needs none of them yet (up to SCANS_PER_WRITE, inside the
    lead): their CAN frames go in one TCP write before the scan loop's clock says they were sent,
    so a read at the service's time still finds every frame stamped up to it."""
    bus = rig.can_bus
    bus.cork()
    try:
        for _ in range(SCANS_PER_WRITE):
            rig.advance(rig.scan_s)
            service_t = times[0]
            if times[1] < service_t + rig.scan_s or rig.t_s >= service_t + lead_s - 1e-9 \
                    or not may_scan(rig, service_t):
                break   # the service waits for this scan, the lead is used up, or an export is next
            rig.plc.publish(sync_point(service_t, sync_s))
    finally:
        bus.flush()
    times[1] = rig.t_s


def sleep_until_woken(times: memoryview, requests: select.poll) -> None:
    """Sleep until a request comes or the service's clock moves: the service, seeing ``times[2]`` set
    as it moves its clock, sends a wake-up (plc_sim.remote). A test stopped between two runs, a service
    stalled on its disk: the nap's polling was ~14 % of a core for a clock standing still."""
    still_at = times[0]
    times[2] = 1.0
    if times[0] == still_at:   # it did not move meanwhile: its next move sees the flag
        requests.poll(WOKEN_WITHIN_MS)
    times[2] = 0.0

"""CPU time of one scan of the simulator's scan loop (soft PLC, plant, thermocouple frames to the
socketcand server, DB12 published), built as `plc_sim.scan_loop` builds its rig but in this process
and without a service: the rig held in braking (20 km/h, 20 kN, the brake loop on 2.5 kW above
free roll), four scans per CAN write as `plc_sim.lockstep.scans_ahead` sends them.

Prints the fewest CPU µs a scan of ``--repeats`` rounds of ``--scans`` scans (thread time, so
another process's load moves it less than a wall time). Against a baseline, in one command:

    python bench/against.py REF --rounds 3 --pattern "scan ([0-9.]+) µs" -- scan.py
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from _timing import machine

from drivers.config import WireConfig
from drivers.s7.dbmap import COMMANDS, PARAMETERS
from plc_sim.harness import SERVICE_SIM_DEFAULTS, _wired
from plc_sim.lockstep import SCANS_PER_WRITE
from plc_sim.rig import SimulatedRig
from plc_sim.shared import SharedMemory

WARM_UP_S = 600.0   # spin-up, the axle load and the brake loop settled


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--wheel", default="dual-steel")
    parser.add_argument("--scans", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        options = {**SERVICE_SIM_DEFAULTS, "wheel": args.wheel}
        config, sim_options = _wired(WireConfig(), options, str(Path(scratch) / "camera"), True)
        memory = SharedMemory.create(Path(scratch) / "memory")
        rig = SimulatedRig(config, sim_options, memory=memory)
        try:
            memory.write(PARAMETERS, {"watchdog_timeout_s": 0.0})   # no service beats: no watchdog
            memory.write(COMMANDS, {"speed_setpoint_kmh": 20.0, "force_setpoint_n": 20000.0, "drive_on": True,
                                    "load_on": True})
            bus = rig.can_bus

            def scans(n: int) -> None:
                for _ in range(n // SCANS_PER_WRITE):
                    bus.cork()
                    for _ in range(SCANS_PER_WRITE):
                        rig.advance(rig.scan_s)
                        rig.plc.publish(rig.t_s)
                    bus.flush()

            scans(int(WARM_UP_S / rig.scan_s))
            free_roll_w = rig.plant.driving_power_w
            memory.write(COMMANDS, {"power_setpoint_w": free_roll_w + 2500.0, "brake_loop_on": True})
            scans(int(WARM_UP_S / rig.scan_s))
            rounds = []
            for _ in range(args.repeats):
                start = time.thread_time()
                scans(args.scans)
                rounds.append((time.thread_time() - start) / args.scans * 1e6)
            plant = rig.plant
            print(f"machine: {machine()}")
            print(f"{args.wheel} braking at {plant.braking_power_w:.0f} W, {plant.speed_kmh:.1f} km/h, "
                  f"{plant.axle_force_n / 1000:.1f} kN")
            print(f"scan {min(rounds):.1f} µs CPU (fewest of {args.repeats} rounds of {args.scans}; median "
                  f"{statistics.median(rounds):.1f} µs)")
        finally:
            rig.close()
            memory.close()


if __name__ == "__main__":
    main()

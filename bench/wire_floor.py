"""The bare-wire floor of a simulated test: the same count of S7 writes and reads, Modbus reads and
CAN frames through the same libraries on loopback (python-snap7, pymodbus, python-can's socketcand
client), with nothing else — no simulator, no protocol, no files. bench/protocol.py runs it after
the test and prints the test's wall time as a ratio of it.

The peers sit where the test's do: the S7 and Modbus servers in a process on the service's CPU,
the CAN frames sent from a process on the other CPU (as the scan loop sends them).

    python bench/wire_floor.py --seconds 28800     # the counts of an 8 h test at its rates
"""

from __future__ import annotations

import argparse
import asyncio
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import can  # noqa: E402
import snap7  # noqa: E402
from pymodbus.client import ModbusTcpClient  # noqa: E402
from pymodbus.server import ModbusTcpServer  # noqa: E402
from pymodbus.simulator import DataType, SimData, SimDevice  # noqa: E402
from snap7 import SrvArea  # noqa: E402

from drivers.s7.dbmap import BLOCKS, COMMANDS, MEASUREMENTS  # noqa: E402
from plc_sim.harness import free_port  # noqa: E402
from plc_sim.socketcand import SocketcandServer  # noqa: E402

FRAME_IDS = (0x101, 0x102)   # two high-resolution frames each 0.1 s, as the module sends


def _pin(cpu: int | None) -> None:
    if cpu is not None and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {cpu})


def serve_plc_and_loadcell(s7_port: int, modbus_port: int, cpu: int | None) -> None:
    """Child: a bare snap7 server with the DB map's blocks and a bare pymodbus server."""
    _pin(cpu)
    server = snap7.Server(log=False)
    for block in BLOCKS:
        server.register_area(SrvArea.DB, block.number, bytearray(block.size))
    server.start_to("127.0.0.1", s7_port)
    device = SimDevice(id=1, simdata=[SimData(0, count=128, values=0, datatype=DataType.REGISTERS)])

    async def modbus() -> None:
        await ModbusTcpServer(device, address=("127.0.0.1", modbus_port)).serve_forever()

    print("ready", flush=True)
    try:
        asyncio.run(modbus())
    finally:
        server.stop()


def send_frames(can_port: int, frames: int, cpu: int | None) -> None:
    """Child: a socketcand server that sends ``frames`` frames to its first client, then waits."""
    _pin(cpu)
    server = SocketcandServer(can_port)
    print("ready", flush=True)
    if not server.wait_for_clients(1, timeout_s=30):
        return
    for n in range(frames):
        server.send(can.Message(arbitration_id=FRAME_IDS[n % 2], data=bytes(8), is_extended_id=False,
                                timestamp=n * 0.05))
    time.sleep(60)


def _child(*args: str) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, __file__, *args], stdout=subprocess.PIPE, text=True,
                            start_new_session=True)
    if proc.stdout.readline().strip() != "ready":
        raise RuntimeError(f"wire-floor peer {args[0]} did not start")
    return proc


def measure(s7_writes: int, s7_reads: int, modbus_reads: int, can_frames: int) -> float:
    """Wall time of those round trips and frames, interleaved per second as a test makes them."""
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    service_cpu, other_cpu = (cpus[0], cpus[-1]) if len(cpus) >= 2 else (None, None)
    s7_port, modbus_port, can_port = free_port(), free_port(), free_port()
    affinity = os.sched_getaffinity(0) if service_cpu is not None else None
    peers = [_child("serve", str(s7_port), str(modbus_port), str(service_cpu)),
             _child("frames", str(can_port), str(can_frames), str(other_cpu))]
    try:
        _pin(service_cpu)
        plc = snap7.Client()
        plc.connect("127.0.0.1", 0, 1, s7_port)
        cell = ModbusTcpClient("127.0.0.1", port=modbus_port, timeout=1.0, retries=0)
        cell.connect()
        bus = can.Bus(interface="socketcand", host="127.0.0.1", port=can_port, channel="can0")
        heartbeat = COMMANDS.field("heartbeat")
        seconds = max(s7_writes, s7_reads, modbus_reads, 1)
        per_second = can_frames / seconds
        received = 0
        start = time.perf_counter()
        for n in range(seconds):
            if n < s7_writes:
                plc.db_write(COMMANDS.number, heartbeat.offset, heartbeat.pack(n % 32768))
            if n < s7_reads:
                plc.db_read(MEASUREMENTS.number, 0, MEASUREMENTS.size)
            if n < modbus_reads:
                cell.read_holding_registers(100, count=2, device_id=1)
            due = min(can_frames, round((n + 1) * per_second))
            while received < due:
                if bus.recv(timeout=5.0) is None:
                    raise RuntimeError(f"CAN frames stopped after {received} of {can_frames}")
                received += 1
        wall = time.perf_counter() - start
        bus.shutdown()
        cell.close()
        plc.disconnect()
        return wall
    finally:
        if affinity is not None:
            os.sched_setaffinity(0, affinity)
        for peer in peers:
            peer.kill()
            peer.wait()


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] in ("serve", "frames"):
        kind, *rest = sys.argv[1:]
        cpu = None if rest[-1] == "None" else int(rest[-1])
        if kind == "serve":
            serve_plc_and_loadcell(int(rest[0]), int(rest[1]), cpu)
        else:
            send_frames(int(rest[0]), int(rest[1]), cpu)
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=int, default=28800, help="simulated seconds at the test's rates")
    args = parser.parse_args()
    n = args.seconds
    wall = measure(n, n, n, 20 * n)
    print(f"bare-wire floor for {n} s: {n} S7 writes, {n} S7 reads, {n} Modbus reads, {20 * n} CAN frames: "
          f"{wall:.1f} s ({wall / n * 1e6:.0f} µs per simulated second)")


if __name__ == "__main__":
    main()

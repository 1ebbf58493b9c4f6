"""The simulated PLC's S7 server and the load cell's Modbus server in a process of their own.

They serve the DBs and the force of a SharedMemory that the scan loop (plc_sim.process) fills
from another process, so requests are answered at once however busy the scan loop is.
"""

from __future__ import annotations

import os
from multiprocessing.connection import Connection
from pathlib import Path

from drivers.config import WireConfig

from .child import answer, connection_from_argv
from .faults import drill, remote, remote_calls
from .modbus_server import LoadCellServer
from .s7_server import S7Server
from .shared import SharedMemory


class Servers:
    """The PLC's S7 server and the load cell's Modbus server, and their faults; on ``memory`` when
    the scan loop is another process, else on memory of their own (the in-process SimulatedRig).
    They listen on the config's addresses (127.0.0.1 by default)."""

    def __init__(self, config: WireConfig, memory: SharedMemory | None = None) -> None:
        self.s7 = S7Server(config.plc.port, memory=memory, host=config.plc.host).start()
        force = None if memory is None else (lambda: memory.force_n)
        try:
            self.loadcell = LoadCellServer(config.loadcell, force_source=force).start()
        except Exception:
            self.s7.stop()
            raise

    @remote
    def command_log(self, since_mono_s: float = 0.0) -> list[tuple[float, bytes]]:
        """The S7 writes to DB11 since a monotonic time (plc_sim.wire_log)."""
        return self.s7.commands.since(since_mono_s)

    @drill("plc-drop", "the PLC's Ethernet link goes down")
    def drop_s7(self) -> None:
        """The PLC's Ethernet link goes down (the server stops answering connections)."""
        self.s7.stop()

    @remote
    def restore_s7(self) -> None:
        if not self.s7.running:
            self.s7.start()

    @drill("plc-freeze", "the PLC stops answering; its TCP connection stays open")
    def freeze_s7(self) -> None:
        self.s7.freeze()

    @remote
    def thaw_s7(self) -> None:
        self.s7.thaw()

    @drill("loadcell-offline", "the WP231 load cell stops answering on Modbus")
    def loadcell_offline(self) -> None:
        self.loadcell.stop()

    @remote
    def loadcell_online(self) -> None:
        if not self.loadcell.running:
            self.loadcell.start()

    @remote
    def rest(self) -> None:
        """Between two tests: every fault of the servers' taken back (the link up, answering)."""
        self.restore_s7()
        self.thaw_s7()
        self.loadcell_online()

    def close(self) -> None:
        self.s7.stop()
        self.loadcell.close()



CALLS = remote_calls(Servers)   # what the servers' process answers

def main(conn: Connection, memory_path: Path) -> None:
    """The servers on the parent's connection, over the PLC memory at ``memory_path``."""
    config, cpu = conn.recv()
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})   # the service's CPU: these run while it waits for them
    memory = SharedMemory(memory_path)
    try:
        servers = Servers(config, memory)
    except Exception as exc:
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        memory.close()
        return
    conn.send(("ok", None))
    try:
        while True:
            try:
                request, args = conn.recv()
            except EOFError:
                break
            if request == "close":
                break
            answer(conn, servers, CALLS, request, args)
    finally:
        servers.close()
        memory.close()
        conn.close()


if __name__ == "__main__":
    main(*connection_from_argv())

"""The PLC's side of the S7 wire: a python-snap7 server hosting the DBs of drivers.s7.dbmap."""

from __future__ import annotations

import logging
import time

import snap7
from snap7 import SrvArea
from snap7.datatypes import S7Area

from drivers.s7.dbmap import BLOCKS, COMMANDS, DataBlock

from .shared import PlcMemory
from .wire_log import CommandLog

logging.getLogger("snap7.server").setLevel(logging.ERROR)  # it logs every unknown-area request


class _PutGetOff(snap7.Server):
    """A CPU whose "Permit access with PUT/GET" is off: it refuses every remote read and write with
    0x8104 (what snap7 reports as "function not available"). Overrides python-snap7 server internals."""

    def _handle_read_area(self, request, client_address):   # noqa: ANN001, ANN202 (snap7's signature)
        return self._build_error_response(request, 0x8104)

    _handle_write_area = _handle_read_area


class S7Server:
    """snap7 server whose DBs are the simulated PLC's own memory (no copies).

    ``memory`` is a PlcMemory of this process, or the SharedMemory of the simulator's processes.
    snap7's server takes ``area_locks[key]`` around every access; we put the memory's AreaLock
    there (one for all DBs), which also excludes the other process and gates requests while
    frozen. Those two dicts are internals of python-snap7's pure-Python server (3.x):
    tests/plc_sim/test_process.py fails first if they change.
    """

    def __init__(self, port: int, blocks: tuple[DataBlock, ...] = BLOCKS, memory: PlcMemory | None = None,
                 host: str = "127.0.0.1", put_get: bool = True) -> None:
        """``blocks`` make a memory of this process when no ``memory`` is given; ``host`` is the
        address to listen on (loopback unless told otherwise: python-snap7 binds 0.0.0.0 itself)."""
        self.port, self.host, self.put_get = port, host, put_get
        self.memory = memory if memory is not None else PlcMemory(blocks)
        self._server: snap7.Server | None = None
        self.frozen = False
        self.commands = CommandLog()   # each write to DB11 as it lands (bench/reaction.py)

    def start(self) -> S7Server:
        server = (snap7.Server if self.put_get else _PutGetOff)(log=False)
        for number, area in self.memory.areas.items():
            server.register_area(SrvArea.DB, number, bytearray(len(area)))
            server.memory_areas[(S7Area.DB, number)] = area
            server.area_locks[(S7Area.DB, number)] = self.memory.lock
        server.set_events_callback(self._event)
        server.start_to(self.host, self.port)
        self._server = server
        return self

    def _event(self, event: snap7.SrvEvent) -> None:
        """python-snap7 calls this from the request's thread after a write, before the answer."""
        if event.EvtCode == snap7.server.EVC_DATA_WRITE and event.EvtParam2 == COMMANDS.number:
            stamp = time.monotonic()
            with self.memory.lock.held():
                self.commands.writes.append((stamp, bytes(self.memory.areas[COMMANDS.number])))

    def stop(self) -> None:
        if self._server is not None:
            self.thaw()
            self._server.stop()
            self._server.destroy()
            self._server = None

    @property
    def running(self) -> bool:
        return self._server is not None

    def freeze(self) -> None:
        """Fault: the PLC stops answering (clients time out) while the TCP link stays up."""
        self.memory.lock.freeze()
        self.frozen = True

    def thaw(self) -> None:
        self.memory.lock.thaw()
        self.frozen = False

    def __enter__(self) -> S7Server:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

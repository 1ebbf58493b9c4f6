"""The PLC's side of the S7 wire: a python-snap7 server hosting the DBs of drivers.s7.dbmap."""

from __future__ import annotations

import logging
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from typing import Any

import snap7
from snap7 import SrvArea
from snap7.datatypes import S7Area

from drivers.s7.dbmap import BLOCKS, DataBlock

from .shared import AreaLock, SharedMemory

logging.getLogger("snap7.server").setLevel(logging.ERROR)  # it logs every unknown-area request


class S7Server:
    """snap7 server whose DBs are the simulated PLC's own memory (no copies).

    The DBs are our bytearrays, or views of a SharedMemory when the scan loop runs in another
    process. snap7's server takes ``area_locks[key]`` around every access; we put our AreaLock
    there (one for all DBs), which also excludes the other process and gates requests while
    frozen. Those two dicts are internals of python-snap7's pure-Python server (3.x):
    tests/plc_sim/test_shared_memory.py fails first if they change.
    """

    def __init__(self, port: int, blocks: tuple[DataBlock, ...] = BLOCKS, memory: SharedMemory | None = None) -> None:
        self.port = port
        self.blocks = {b.number: b for b in blocks}
        if memory is not None:
            self.areas: dict[int, bytearray | memoryview] = {n: memory.areas[n] for n in self.blocks}
            self.lock = memory.lock
        else:
            self.areas = {b.number: bytearray(b.size) for b in blocks}
            self.lock = AreaLock()
        self._server: snap7.Server | None = None
        self.frozen = False

    def start(self) -> S7Server:
        server = snap7.Server(log=False)
        for number, area in self.areas.items():
            server.register_area(SrvArea.DB, number, bytearray(len(area)))
            server.memory_areas[(S7Area.DB, number)] = area
            server.area_locks[(S7Area.DB, number)] = self.lock
        server.start(tcp_port=self.port)
        self._server = server
        return self

    def stop(self) -> None:
        if self._server is not None:
            self.thaw()
            self._server.stop()
            self._server.destroy()
            self._server = None

    @property
    def running(self) -> bool:
        return self._server is not None

    def read(self, block: DataBlock) -> dict[str, Any]:
        with self.lock.held():
            return block.decode(bytes(self.areas[block.number]))

    def write(self, block: DataBlock, values: Mapping[str, Any]) -> None:
        with self.lock.held():
            block.encode(values, self.areas[block.number])

    @contextmanager
    def locked(self, block: DataBlock) -> Iterator[bytearray | memoryview]:
        """Hold the DBs while a scan cycle updates one, so a client never reads half a cycle."""
        with self.lock.held():
            yield self.areas[block.number]

    def freeze(self) -> None:
        """Fault: the PLC stops answering (clients time out) while the TCP link stays up."""
        self.lock.freeze()
        self.frozen = True

    def thaw(self) -> None:
        self.lock.thaw()
        self.frozen = False

    def __enter__(self) -> S7Server:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

"""The PLC's side of the S7 wire: a python-snap7 server hosting the DBs of drivers.s7.dbmap."""

from __future__ import annotations

import logging
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from typing import Any

import snap7
from snap7 import SrvArea

from drivers.s7.dbmap import BLOCKS, DataBlock

logging.getLogger("snap7.server").setLevel(logging.ERROR)  # it logs every unknown-area request


class S7Server:
    """snap7 server whose DB bytearrays are shared with the simulated PLC (no copies)."""

    def __init__(self, port: int, blocks: tuple[DataBlock, ...] = BLOCKS) -> None:
        self.port = port
        self.blocks = {b.number: b for b in blocks}
        self.areas = {b.number: bytearray(b.size) for b in blocks}
        self._server: snap7.Server | None = None
        self.frozen = False

    def start(self) -> S7Server:
        server = snap7.Server(log=False)
        for number, area in self.areas.items():
            server.register_area(SrvArea.DB, number, area)
        server.start(tcp_port=self.port)
        self._server = server
        return self

    def stop(self) -> None:
        if self._server is not None:
            if self.frozen:
                self.thaw()
            self._server.stop()
            self._server.destroy()
            self._server = None

    @property
    def running(self) -> bool:
        return self._server is not None

    def read(self, block: DataBlock) -> dict[str, Any]:
        return block.decode(self.areas[block.number])

    def write(self, block: DataBlock, values: Mapping[str, Any]) -> None:
        block.encode(values, self.areas[block.number])

    @contextmanager
    def locked(self, block: DataBlock) -> Iterator[bytearray]:
        """Hold the area while a scan cycle updates it, so a client never reads half a cycle."""
        if self._server is None or self.frozen:
            yield self.areas[block.number]
            return
        self._server.lock_area(SrvArea.DB, block.number)
        try:
            yield self.areas[block.number]
        finally:
            self._server.unlock_area(SrvArea.DB, block.number)

    def freeze(self) -> None:
        """Fault: the PLC stops answering (clients time out) while the TCP link stays up."""
        if self._server is not None and not self.frozen:
            for number in self.areas:
                self._server.lock_area(SrvArea.DB, number)
            self.frozen = True

    def thaw(self) -> None:
        if self._server is not None and self.frozen:
            for number in self.areas:
                self._server.unlock_area(SrvArea.DB, number)
            self.frozen = False

    def __enter__(self) -> S7Server:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

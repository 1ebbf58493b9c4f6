"""The PLC's memory shared between two processes: the scan loop in one, the S7 and Modbus
servers in the other (so that a busy scan loop never holds the servers' GIL).

One small file, mapped by both: DB10, DB11, DB12 back to back, then the load cell's force.
`AreaLock` guards it: a thread lock for the threads of one process, an flock for the other
process, and a gate the servers' requests wait at while the PLC is "frozen".
"""

from __future__ import annotations

import mmap
import os
import struct
import threading
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from drivers.s7.dbmap import BLOCKS, DataBlock

try:
    import fcntl  # POSIX: the simulator's processes exist there only (plc_sim.process)
except ImportError:   # Windows: the in-process simulator needs no file lock
    fcntl = None

_FORCE = struct.Struct("d")


class AreaLock:
    """What snap7's server takes around each access to a DB (acquire/release, as threading.Lock).

    The servers' requests wait at the gate while frozen; the PLC's own scan uses `held()`,
    which skips the gate, so a frozen communication stack never stops the plant.
    """

    def __init__(self, fd: int | None = None) -> None:
        self._local = threading.Lock()
        self._fd = fd
        self._open = threading.Event()
        self._open.set()

    def acquire(self, blocking: bool = True, timeout: float = -1) -> bool:
        self._open.wait()
        return self._take()

    def _take(self) -> bool:
        self._local.acquire()
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_EX)
        return True

    def release(self) -> None:
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
        self._local.release()

    __enter__ = acquire

    def __exit__(self, *exc: object) -> None:
        self.release()

    @contextmanager
    def held(self) -> Iterator[None]:
        self._take()
        try:
            yield
        finally:
            self.release()

    def freeze(self) -> None:
        self._open.clear()

    def thaw(self) -> None:
        self._open.set()


def _layout(blocks: tuple[DataBlock, ...]) -> tuple[dict[int, tuple[int, int]], int, int]:
    offsets, at = {}, 0
    for block in blocks:
        offsets[block.number] = (at, block.size)
        at += block.size
    force_at = (at + 7) // 8 * 8
    return offsets, force_at, force_at + _FORCE.size


class SharedMemory:
    """The DBs and the force in a file mapped by both processes (create it once, open it twice)."""

    def __init__(self, path: str | Path, blocks: tuple[DataBlock, ...] = BLOCKS) -> None:
        if fcntl is None:
            raise OSError("shared PLC memory needs POSIX file locks (Linux or macOS)")
        self.path = Path(path)
        self.blocks = {b.number: b for b in blocks}
        offsets, self._force_at, size = _layout(blocks)
        self._fd = os.open(self.path, os.O_RDWR)   # this process's own open file: its own flock
        if os.fstat(self._fd).st_size < size:
            os.ftruncate(self._fd, size)
        self._map = mmap.mmap(self._fd, size)
        self._view = view = memoryview(self._map)
        self.areas: dict[int, memoryview] = {n: view[at:at + length] for n, (at, length) in offsets.items()}
        self._force = view[self._force_at:self._force_at + _FORCE.size]
        self.lock = AreaLock(self._fd)

    @classmethod
    def create(cls, path: str | Path, blocks: tuple[DataBlock, ...] = BLOCKS) -> SharedMemory:
        Path(path).write_bytes(bytes(_layout(blocks)[2]))
        return cls(path, blocks)

    # the part of S7Server's interface the soft PLC uses
    def read(self, block: DataBlock) -> dict[str, Any]:
        with self.lock.held():
            return block.decode(bytes(self.areas[block.number]))

    def write(self, block: DataBlock, values: Mapping[str, Any]) -> None:
        with self.lock.held():
            image = bytearray(self.areas[block.number])
            block.encode(values, image)
            self.areas[block.number][:] = image

    @contextmanager
    def locked(self, block: DataBlock) -> Iterator[memoryview]:
        with self.lock.held():
            yield self.areas[block.number]

    @property
    def force_n(self) -> float:
        return _FORCE.unpack(self._force)[0]   # 8 aligned bytes: one store, never torn

    def set_force_n(self, force_n: float) -> None:
        _FORCE.pack_into(self._force, 0, force_n)

    def close(self) -> None:
        for view in (self._force, *self.areas.values(), self._view):
            view.release()
        self._map.close()
        os.close(self._fd)

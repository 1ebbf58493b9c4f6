"""The soft PLC's memory: its DBs and the lock every access takes.

`PlcMemory` is that memory in one process. `SharedMemory` puts it in a small file that the
simulator's processes all map (plc_sim.process): DB10, DB11, DB12 back to back, the load cell's
force, and the two clocks that keep the scan loop in step with the service. `AreaLock` guards
the DBs: a thread lock for one process's threads, an flock for the other process, and a gate
the servers' requests wait at while the PLC is "frozen".
"""

from __future__ import annotations

import mmap
import os
import struct
import threading
from collections.abc import Mapping
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any

from drivers.s7.dbmap import BLOCKS, DataBlock

from .pace import SLOTS as PACE_SLOTS
from .pace import Pace

try:
    import fcntl  # POSIX: the simulator's processes exist there only (plc_sim.process)
except ImportError:   # Windows: the in-process simulator needs no file lock
    fcntl = None

_DOUBLE = struct.Struct("d")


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
        self._held = _Held(self)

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

    def held(self) -> _Held:
        """The lock as a context manager that skips the gate."""
        return self._held

    def holding(self, area: bytearray | memoryview) -> _Holding:
        """`held`, giving ``area`` to the ``with`` block."""
        return _Holding(self, area)

    def freeze(self) -> None:
        self._open.clear()

    def thaw(self) -> None:
        self._open.set()


class _Held:
    """`AreaLock.held`: a class, not a generator context manager, as every scan takes it twice
    (contextlib's costs ~3 µs a use, the lock's own take and release ~2 µs)."""

    __slots__ = ("lock",)

    def __init__(self, lock: AreaLock) -> None:
        self.lock = lock

    def __enter__(self) -> None:
        self.lock._take()

    def __exit__(self, *exc: object) -> None:
        self.lock.release()


class _Holding(_Held):
    __slots__ = ("area",)

    def __init__(self, lock: AreaLock, area: bytearray | memoryview) -> None:
        self.lock, self.area = lock, area

    def __enter__(self) -> bytearray | memoryview:
        self.lock._take()
        return self.area


def _layout(blocks: tuple[DataBlock, ...]) -> tuple[dict[int, tuple[int, int]], int, int]:
    """DB offsets and sizes, then the offset of the doubles (force, service clock, scan clock, the scan
    loop's asleep flag, the real-time pace's anchor: plc_sim.pace), total."""
    offsets, at = {}, 0
    for block in blocks:
        offsets[block.number] = (at, block.size)
        at += block.size
    doubles_at = (at + 7) // 8 * 8
    return offsets, doubles_at, doubles_at + (4 + PACE_SLOTS) * _DOUBLE.size


class PlcMemory:
    """The DBs as bytearrays of this process (the in-process simulator)."""

    def __init__(self, blocks: tuple[DataBlock, ...] = BLOCKS) -> None:
        self.areas: dict[int, bytearray | memoryview] = {b.number: bytearray(b.size) for b in blocks}
        self.lock = AreaLock()

    def read(self, block: DataBlock) -> dict[str, Any]:
        with self.lock.held():
            return block.decode(bytes(self.areas[block.number]))

    def write(self, block: DataBlock, values: Mapping[str, Any]) -> None:
        with self.lock.held():
            block.encode(values, self.areas[block.number])

    def locked(self, block: DataBlock) -> AbstractContextManager[bytearray | memoryview]:
        """Hold the DBs while a scan cycle updates one, so a client never reads half a cycle."""
        return self.lock.holding(self.areas[block.number])


class SharedMemory(PlcMemory):
    """The DBs, the force and the clocks in a file every simulator process maps (create it once,
    then open it in each process)."""

    def __init__(self, path: str | Path, blocks: tuple[DataBlock, ...] = BLOCKS) -> None:
        if fcntl is None:
            raise OSError("shared PLC memory needs POSIX file locks (Linux or macOS)")
        self.path = Path(path)
        offsets, doubles_at, size = _layout(blocks)
        self._fd = os.open(self.path, os.O_RDWR)   # this process's own open file: its own flock
        if os.fstat(self._fd).st_size < size:
            os.ftruncate(self._fd, size)
        self._map = mmap.mmap(self._fd, size)
        self._view = view = memoryview(self._map)
        self.areas = {n: view[at:at + length] for n, (at, length) in offsets.items()}
        self._force = view[doubles_at:doubles_at + _DOUBLE.size]
        # [service clock s, scan loop clock s, 1.0 while the scan loop sleeps until woken (plc_sim.lockstep)]:
        # 8 aligned bytes each, so a store is never torn
        clocks_at = doubles_at + _DOUBLE.size
        self.clocks = view[clocks_at:clocks_at + 3 * _DOUBLE.size].cast("d")
        self.pace = Pace(view[clocks_at + 3 * _DOUBLE.size:size].cast("d"))
        self.lock = AreaLock(self._fd)

    @classmethod
    def create(cls, path: str | Path, blocks: tuple[DataBlock, ...] = BLOCKS) -> SharedMemory:
        Path(path).write_bytes(bytes(_layout(blocks)[2]))
        return cls(path, blocks)

    @property
    def force_n(self) -> float:
        return _DOUBLE.unpack(self._force)[0]

    def set_force_n(self, force_n: float) -> None:
        _DOUBLE.pack_into(self._force, 0, force_n)

    def close(self) -> None:
        if self._map.closed:
            return
        for view in (self._force, self.clocks, self.pace.cells, *self.areas.values(), self._view):
            view.release()
        self._map.close()
        os.close(self._fd)

"""Blocking waits between the service and the scan loop (plc_sim.process), instead of spinning.

Each side that has to wait for the other raises its flag in shared memory, looks once more, and
blocks on a pipe; the other side rings (writes a byte) after it moves its clock, but only while the
flag is up, so a run where neither waits makes no system call. A ring lost to a race between the
flag and the clock costs one ``timeout_s``, no more. Spinning kept each waiting side on a core: two
simulated tests at once (two pytest workers on two cores) spent a core's worth on waiting.
A pipe, not a futex or an eventfd: POSIX everywhere the simulator's processes run.
"""

from __future__ import annotations

import os
import select
from collections.abc import Callable


class Doorbell:
    """One direction: ``wait`` on the reading end, ``ring`` on the writing end (either may be None
    in a process that holds only the other)."""

    def __init__(self, flag: memoryview, index: int, read_fd: int | None, write_fd: int | None) -> None:
        self.flag, self.index = flag, index
        self.read_fd, self.write_fd = read_fd, write_fd

    @staticmethod
    def pipe() -> tuple[int, int]:
        read_fd, write_fd = os.pipe()
        os.set_blocking(read_fd, False)
        os.set_blocking(write_fd, False)   # a full pipe already wakes the reader: a ring then adds nothing
        return read_fd, write_fd

    def ring(self) -> None:
        if self.flag[self.index]:
            try:
                os.write(self.write_fd, b"\x01")
            except BlockingIOError:
                pass

    def wait(self, still: Callable[[], bool], timeout_s: float, also: int | None = None) -> None:
        """Block until rung (or ``also``, a file descriptor, is readable, or the timeout) while
        ``still()`` says the wait is needed."""
        self.flag[self.index] = 1.0
        try:
            if still():
                select.select([self.read_fd] if also is None else [self.read_fd, also], [], [], timeout_s)
        finally:
            self.flag[self.index] = 0.0
        try:
            os.read(self.read_fd, 4096)
        except BlockingIOError:
            pass

    def close(self) -> None:
        for fd in (self.read_fd, self.write_fd):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.read_fd = self.write_fd = None

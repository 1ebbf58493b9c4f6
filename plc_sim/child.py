"""A helper process of the simulator: `python -m MODULE FD PATH`, requests over a socket pair.

A fresh interpreter rather than multiprocessing's spawn, which would re-run the caller's
``__main__`` (a script without a main guard could not use the simulator); or, where
``PLC_SIM_ZYGOTE`` names one, forked from a process that has its imports done (plc_sim.zygote).
"""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
from collections.abc import Collection
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from . import zygote


class SimulatorGone(RuntimeError):
    """A simulator process ended, or stopped answering, while the service still used it."""


class Forked:
    """A process the zygote forked, through its pidfd: the zygote reaps it, so no exit status here."""

    def __init__(self, pid: int, pidfd: int) -> None:
        self.pid, self._pidfd = pid, pidfd
        self._ended = False
        self._exit = select.poll()   # not select(): a busy process's descriptors can pass 1024
        self._exit.register(pidfd, select.POLLIN)

    def running(self, timeout_s: float = 0.0) -> bool:
        if not self._ended and self._exit.poll(int(timeout_s * 1000)):
            self._ended = True
            self._exit.unregister(self._pidfd)
            os.close(self._pidfd)
        return not self._ended

    def wait(self, timeout: float) -> None:
        if self.running(timeout):
            raise subprocess.TimeoutExpired(f"simulator process {self.pid}", timeout)

    def kill(self) -> None:
        if self.running():
            signal.pidfd_send_signal(self._pidfd, signal.SIGKILL)


class Started:
    """A process started as a fresh interpreter (subprocess.Popen), seen as a Forked one is."""

    def __init__(self, process: subprocess.Popen) -> None:
        self.pid, self._process = process.pid, process

    def running(self) -> bool:
        return self._process.poll() is None

    def wait(self, timeout: float) -> None:
        self._process.wait(timeout=timeout)

    def kill(self) -> None:
        self._process.kill()


def _start(module: str, fd: int, path: str | Path) -> Forked | Started:
    """``module``'s process on ``fd``: from the zygote that ``PLC_SIM_ZYGOTE`` names, else a fresh interpreter."""
    socket_path = os.environ.get(zygote.VARIABLE)
    if socket_path:
        try:
            return Forked(*zygote.fork(socket_path, module, fd, Path(path)))
        except OSError:   # gone or not there (a stale variable): the process starts as it would without
            pass
    # a session of its own: Ctrl-C stops the test, and the test then stops the simulated rig
    return Started(subprocess.Popen([sys.executable, "-m", module, str(fd), str(path)], pass_fds=[fd],
                                    start_new_session=True))


class Child:
    """The parent's end: start the process, send it one greeting, then make calls."""

    def __init__(self, module: str, path: str | Path, greeting: Any, what: str, timeout_s: float = 60.0) -> None:
        self.what = what
        parent, child = socket.socketpair()
        try:
            self.process = _start(module, child.fileno(), path)
        finally:
            child.close()
        self.conn = Connection(parent.detach())
        self.conn.send(greeting)
        self.started = self.reply("starting", timeout_s)

    def reply(self, doing: str, timeout_s: float) -> Any:
        if not self.conn.poll(timeout_s):
            self.close()
            raise SimulatorGone(f"the {self.what} did not answer {doing} within {timeout_s:g} s")
        try:
            status, value = self.conn.recv()
        except (EOFError, OSError):
            raise SimulatorGone(f"the {self.what} ended while {doing}") from None
        if status == "error":
            raise RuntimeError(f"{self.what}: {value}")
        return value

    def call(self, name: str, *args: Any, timeout_s: float = 10.0) -> Any:
        if not self.alive():
            raise SimulatorGone(f"the {self.what} is not running")
        self.conn.send((name, args))
        return self.reply(name, timeout_s)

    def alive(self) -> bool:
        return self.process.running()

    def close(self) -> None:
        if self.alive():
            try:
                self.conn.send(("close", ()))
                self.process.wait(timeout=10)
            except (OSError, subprocess.TimeoutExpired):
                self.process.kill()
                self.process.wait(5)
        if not self.conn.closed:
            self.conn.close()


def answer(conn: Connection, target: object, allowed: Collection[str], request: str, args: tuple) -> None:
    """The child's end of one call: ``target.request(*args)``, the result or the error sent back."""
    if request not in allowed:
        conn.send(("error", f"no request {request!r} here"))
        return
    try:
        conn.send(("ok", getattr(target, request)(*args)))
    except Exception as exc:
        conn.send(("error", f"{type(exc).__name__}: {exc}"))


def connection_from_argv() -> tuple[Connection, Path]:
    return Connection(int(sys.argv[1])), Path(sys.argv[2])

"""A helper process of the simulator: `python -m MODULE FD PATH`, requests over a socket pair.

A fresh interpreter rather than multiprocessing's spawn, which would re-run the caller's
``__main__`` (a script without a main guard could not use the simulator).
"""

from __future__ import annotations

import socket
import subprocess
import sys
from collections.abc import Collection
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any


class SimulatorGone(RuntimeError):
    """A simulator process ended, or stopped answering, while the service still used it."""


class Child:
    """The parent's end: start the process, send it one greeting, then make calls."""

    def __init__(self, module: str, path: str | Path, greeting: Any, what: str, timeout_s: float = 60.0) -> None:
        self.what = what
        parent, child = socket.socketpair()
        # a session of its own: Ctrl-C stops the test, and the test then stops the simulated rig
        self.process = subprocess.Popen([sys.executable, "-m", module, str(child.fileno()), str(path)],
                                        pass_fds=[child.fileno()], start_new_session=True)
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
        return self.process.poll() is None

    def close(self) -> None:
        if self.alive():
            try:
                self.conn.send(("close", ()))
                self.process.wait(timeout=10)
            except (OSError, subprocess.TimeoutExpired):
                self.process.kill()
                self.process.wait(timeout=5)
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

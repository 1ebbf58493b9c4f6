"""The simulator's processes forked from one that has imported them already: `python -m plc_sim.zygote SOCKET`.

Each simulated test starts two processes (the scan loop and the servers), and a fresh interpreter spends
~1.5 s of CPU importing numpy, snap7, pymodbus and python-can before its first scan. A process that runs
many tests (a test suite's worker) can start one zygote and name its socket in ``PLC_SIM_ZYGOTE``: every
process that inherits the variable (the in-process tests, each ``rig-daq run``, the service's workers)
then gets its simulator's processes forked from it. plc_sim.child falls back to a fresh interpreter when
the variable is unset or the zygote does not answer.

Not multiprocessing's forkserver: its children re-run the caller's ``__main__`` (plc_sim.child says why
that is avoided), and it serves one process, not every process of a session. The zygote stays
single-threaded (a fork copies only the forking thread), and a child gets the asker's standard streams,
working folder, environment, umask, priority and cores, its own session, and the zygote's imports.
"""

from __future__ import annotations

import importlib
import json
import os
import select
import signal
import socket
import struct
import subprocess
import sys
import time
import traceback
from multiprocessing.connection import Connection
from pathlib import Path

VARIABLE = "PLC_SIM_ZYGOTE"
# the modules a zygote forks, each with its process's entry point, ``main(conn, memory_path)``
MODULES = ("plc_sim.scan_loop", "plc_sim.servers")
_MAX_REQUEST = 1 << 20   # an environment of a few kB, with room


class ZygoteRefused(RuntimeError):
    """The zygote did not fork the process asked for; the message says why."""


def fork(socket_path: str, module: str, conn_fd: int, memory_path: Path) -> tuple[int, int]:
    """Ask the zygote at ``socket_path`` for ``module``'s process on ``conn_fd``: its (pid, pidfd).

    The pidfd (os.pidfd_open's) becomes readable when the process has ended; the zygote reaps it.
    Raises OSError when the zygote cannot be reached, ZygoteRefused when it answers with an error."""
    request = json.dumps({"module": module, "memory_path": str(memory_path), "cwd": os.getcwd(),
                          "env": dict(os.environ), "nice": os.getpriority(os.PRIO_PROCESS, 0),
                          "cpus": sorted(os.sched_getaffinity(0)), "umask": _umask(),
                          "policy": os.sched_getscheduler(0)}).encode()
    with socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET) as asker:
        asker.settimeout(10.0)
        asker.connect(socket_path)
        socket.send_fds(asker, [request], [conn_fd, 0, 1, 2])
        answer, fds, _, _ = socket.recv_fds(asker, 4096, 1)
    reply = json.loads(answer or b'{"error": "the zygote closed without an answer"}')
    if "error" in reply:
        for fd in fds:
            os.close(fd)
        raise ZygoteRefused(reply["error"])
    return reply["pid"], fds[0]


def _umask() -> int:
    """This process's umask, read without setting it (os.umask would change it for every thread meanwhile)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("Umask:"):
            return int(line.split()[1], 8)
    raise OSError("no Umask line in /proc/self/status")


def _child(entry, conn_fd: int, streams: list[int], request: dict) -> None:
    """In the forked process: the asker's streams, folder and environment, then the entry point."""
    code = 0
    try:
        os.setsid()   # as subprocess's start_new_session: Ctrl-C stops the test, which stops the rig
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)   # a fresh interpreter's
        os.umask(request["umask"])
        for target, fd in enumerate(streams):
            os.dup2(fd, target)
            os.close(fd)
        os.chdir(request["cwd"])
        try:   # the asker's priority and cores, as a Popen's child has them
            os.setpriority(os.PRIO_PROCESS, 0, request["nice"])
        except PermissionError:   # less nice than the zygote, and no right to be: the zygote's
            pass
        os.sched_setaffinity(0, request["cpus"])
        if request["policy"] in (os.SCHED_OTHER, os.SCHED_BATCH, os.SCHED_IDLE):   # a batch job's children are ones
            os.sched_setscheduler(0, request["policy"], os.sched_param(0))
        os.environ.clear()
        os.environ.update(request["env"])
        sys.argv = [request["module"], str(conn_fd), request["memory_path"]]
        entry(Connection(conn_fd), Path(request["memory_path"]))
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    except BaseException:
        traceback.print_exc()
        code = 1
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)


def _serve_one(asker: socket.socket, entries: dict, listener: socket.socket, owner_fd: int) -> None:
    fds: list[int] = []
    try:
        data, fds, _, _ = socket.recv_fds(asker, _MAX_REQUEST, 4)   # read first: the answer is then heard
        _, uid, _ = struct.unpack("3i", asker.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, 12))
        if uid != os.getuid():   # another login's config would be written with this one's rights
            raise PermissionError(f"forks only for user {os.getuid()}, not {uid}")
        request = json.loads(data)
        entry = entries.get(request.get("module"))
        if entry is None or len(fds) != 4:
            raise ValueError(f"forks only {', '.join(MODULES)}, each given its connection and three streams; "
                             f"asked for {request.get('module')!r} with {len(fds)} descriptors")
        pid = os.fork()
        if pid == 0:
            listener.close()
            asker.close()
            os.close(owner_fd)
            _child(entry, fds[0], fds[1:], request)
        pidfd = os.pidfd_open(pid)
        try:
            socket.send_fds(asker, [json.dumps({"pid": pid}).encode()], [pidfd])
        finally:
            os.close(pidfd)
    except (ValueError, KeyError, TypeError, OSError) as exc:
        try:
            asker.send(json.dumps({"error": f"{type(exc).__name__}: {exc}"}).encode())
        except OSError:
            pass
    finally:
        for fd in fds:
            os.close(fd)
        asker.close()


def serve(socket_path: str, owner_fd: int) -> None:
    """Fork the simulator's processes on request until the owner's end of ``owner_fd`` closes."""
    entries = {name: importlib.import_module(name).main for name in MODULES}
    threads = len(os.listdir("/proc/self/task"))
    if threads != 1:   # a fork copies only this thread: a lock another one held would stay held in the child
        sys.exit(f"the simulator's zygote has {threads} threads after its imports; it forks only with one")
    signal.signal(signal.SIGCHLD, signal.SIG_IGN)   # the kernel reaps the children: no zombies
    signal.signal(signal.SIGINT, signal.SIG_IGN)    # the owner's Ctrl-C is the owner's to handle
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    part = f"{socket_path}.part"
    listener.bind(part)
    listener.listen(16)
    os.replace(part, socket_path)   # there once it answers
    try:
        while True:
            ready, _, _ = select.select([listener, owner_fd], [], [])
            if owner_fd in ready:   # the owner ended (or closed its end): so does the zygote
                break
            asker, _ = listener.accept()
            asker.settimeout(5.0)   # an asker that connects and says nothing holds up no other
            _serve_one(asker, entries, listener, owner_fd)
    finally:
        listener.close()
        Path(socket_path).unlink(missing_ok=True)


class Zygote:
    """A zygote of this process's: started here, ended when this process ends or closes it."""

    def __init__(self, folder: Path, timeout_s: float = 60.0) -> None:
        folder.chmod(0o700)   # the socket's folder: this login's only
        self.socket_path = str(folder / "zygote.sock")
        self._owner_r, self._owner_w = os.pipe()
        # numpy's OpenBLAS starts a thread per core at import unless told one: the zygote must have one
        env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
        self.process = subprocess.Popen([sys.executable, "-m", __name__, self.socket_path, str(self._owner_r)],
                                        pass_fds=[self._owner_r], stdin=subprocess.DEVNULL, start_new_session=True,
                                        env=env)
        os.close(self._owner_r)
        deadline = time.monotonic() + timeout_s
        while not os.path.exists(self.socket_path):   # bound once its imports are done
            if self.process.poll() is not None or time.monotonic() > deadline:
                self.close()
                raise RuntimeError(f"the simulator's zygote did not start within {timeout_s:g} s")
            time.sleep(0.02)

    def close(self) -> None:
        if self._owner_w >= 0:
            os.close(self._owner_w)
            self._owner_w = -1
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(timeout=5)


if __name__ == "__main__":
    serve(sys.argv[1], int(sys.argv[2]))

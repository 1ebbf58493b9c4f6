"""The service's tests run in a process of their own, forked from the fork server (rig_daq.forks).

The web server and the acquisition no longer share a GIL. Beside a test thread, each socket write of
the event loop waited for the GIL, so GET /rig waited behind the streams (bench/api.py). The other
way round, an export or a catalog query could delay a tick. The worker is kept for the service's life
and runs one test at a time. Every 20 ms it sends the test's items, already
encoded, and its latest status, in one message. The service's Broadcaster keeps them for the streams.
When the service's process is gone (killed), the worker stops the running test safely, then exits.
It is forked with its libraries imported and with what a fresh interpreter would have inherited from the
service (environment, umask, priority, cores, policy), in a session of its own; where a platform has no
fork server (Windows), it is one: `python -m rig_daq.service.worker FD`.
"""

from __future__ import annotations

import atexit
import multiprocessing.process
import os
import pickle
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import traceback
import weakref
from collections import deque
from dataclasses import dataclass, replace
from multiprocessing.connection import Connection
from pathlib import Path
from queue import Queue
from typing import Any

from rig_daq import forks
from rig_daq.live import sse
from rig_daq.protocol.phases import MANUAL_ABORT, Phase
from rig_daq.runfolder import umask
from rig_daq.schema import Limits, Person

from .messages import Cancel, Cancelled, Done, Failed, Go, Items, Opened, OpenRig, Ready, RunTest, Started, StopTest

FLUSH_S = 0.02            # the test's items reach the service in batches this often (a stream polls at 50 ms)
PARENT_GONE = "the service's process ended"


class WorkerGone(RuntimeError):
    """The test process ended, or did not start, while the service needed it."""


# -- the service's end ---------------------------------------------------------------------------

@dataclass
class FolderView:
    meta: dict[str, Any]
    path: Path


class RemoteTest:
    """The service's view of the test in the worker: what its answers read, and abort."""

    def __init__(self, worker: Worker, meta: dict[str, Any], limits: Limits, path: str,
                 status: dict[str, Any]) -> None:
        self._worker, self.limits, self._status = worker, limits, status
        self.folder = FolderView(meta, Path(path))

    def status(self) -> dict[str, Any]:
        return dict(self._status)

    def update(self, status: dict[str, Any]) -> None:
        """The test's status as the worker last sent it."""
        self._status = status

    @property
    def phase(self) -> Phase:
        return Phase(self._status["phase"])

    @property
    def prediction(self) -> dict[str, Any] | None:
        return self._status.get("prediction")

    def abort(self, reason: str = MANUAL_ABORT, by: Person | None = None) -> None:
        """Ask the test to stop safely, as AlpineTest.abort does."""
        try:
            self._worker.send(StopTest(reason, by))
        except WorkerGone:   # the worker died: its run is being marked interrupted, there is nothing to stop
            pass


class Worker:
    """Start the worker, then send it commands and read what it sends."""

    def __init__(self, rig: OpenRig, timeout_s: float = 60.0) -> None:
        parent, child = socket.socketpair()
        self.conn = Connection(parent.detach())
        forkserver = forks.context()
        self.process: subprocess.Popen | Forked
        if forkserver is None:
            # a session of its own: Ctrl-C reaches the service, whose shutdown stops the test safely
            self.process = subprocess.Popen([sys.executable, "-m", __name__, str(child.fileno())],
                                            pass_fds=[child.fileno()], start_new_session=True)
        else:
            self.process = Forked(forkserver.Process(target=_forked, args=(child, _asker()), name="rig-daq-test"),
                                  self.conn)
        child.close()
        self._send_lock = threading.Lock()
        # the simulator's camera exports and whatever else the worker keeps for a while: in a folder of the
        # service's, which it removes as the worker ends, killed or not (the worker's own would outlive a kill);
        # made once the process is started, so that a start that fails leaves none
        self.temp = tempfile.mkdtemp(prefix="rig-daq-test-")
        try:
            self.send(replace(rig, temp=self.temp))
            if not isinstance(self.receive(timeout_s), Ready):
                raise WorkerGone("the test process did not start")
        except WorkerGone:
            self.close()
            raise

    def send(self, message: object) -> None:
        with self._send_lock:
            try:
                self.conn.send(message)
            except OSError as exc:
                raise WorkerGone(f"the test process is gone ({exc})") from None

    def receive(self, timeout_s: float | None = None) -> object:
        try:
            if timeout_s is not None and not self.conn.poll(timeout_s):
                raise WorkerGone(f"the test process did not answer within {timeout_s:g} s")
            return self.conn.recv()
        except (EOFError, OSError):
            raise WorkerGone("the test process ended") from None

    def alive(self) -> bool:
        return self.process.poll() is None

    def close(self, timeout_s: float = 10.0) -> None:
        """End the worker (a running test is stopped safely first: it sees its parent go)."""
        if not self.conn.closed:
            self.conn.close()
        try:
            self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(timeout=5)
        finally:
            shutil.rmtree(self.temp, ignore_errors=True)


class Forked:
    """The worker forked from the fork server, with the calls the service and its tests make of a Popen."""

    def __init__(self, process: multiprocessing.process.BaseProcess, conn: Connection) -> None:
        self._process = process
        process.start()
        self.pid = process.pid
        _LIVE[self] = conn

    def poll(self) -> int | None:
        return self._process.exitcode

    def wait(self, timeout: float | None = None) -> int:
        self._process.join(timeout)
        if self._process.exitcode is None:
            raise subprocess.TimeoutExpired(f"the test process {self.pid}", timeout or 0.0)
        return self._process.exitcode

    def send_signal(self, sig: int) -> None:
        if self._process.exitcode is None:
            os.kill(self.pid, sig)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


# multiprocessing joins a process's children as it exits, before its descriptors close: a worker the
# service did not end (a crash past its shutdown) would wait for the connection's end, and the service's
# exit for it. Their connections are closed first: each worker then stops its test safely, as it does when
# the service is killed, and the service's exit waits for that.
_LIVE: weakref.WeakKeyDictionary[Forked, Connection] = weakref.WeakKeyDictionary()


@atexit.register
def _close_connections() -> None:
    for conn in list(_LIVE.values()):
        conn.close()


def _asker() -> dict[str, Any]:
    """What a fresh interpreter would have inherited from the service (its folder: multiprocessing's),
    as plc_sim.zygote asks for its children (the layering keeps the two apart). Linux only (the fork
    server's): the umask is read from /proc, not set and set back under the service's other threads."""
    return {"env": dict(os.environ), "umask": umask(), "nice": os.getpriority(os.PRIO_PROCESS, 0),
            "cpus": sorted(os.sched_getaffinity(0)), "policy": os.sched_getscheduler(0)}


# -- the worker's end ----------------------------------------------------------------------------

def _forked(child: socket.socket, asker: dict[str, Any]) -> None:
    """The forked worker: the service's environment, umask, priority and cores, a session of its own
    (as start_new_session gives the fresh interpreter), then the worker's loop."""
    os.setsid()
    os.environ.clear()
    os.environ.update(asker["env"])
    os.umask(asker["umask"])
    os.setpriority(os.PRIO_PROCESS, 0, asker["nice"])
    os.sched_setaffinity(0, asker["cpus"])
    if asker["policy"] in (os.SCHED_OTHER, os.SCHED_BATCH, os.SCHED_IDLE):   # a real-time one needs its priority
        os.sched_setscheduler(0, asker["policy"], os.sched_param(0))
    serve(Connection(child.detach()))


class Outbox:
    """The test's broadcaster in the worker: items encoded here, sent in batches with the status."""

    listening = True

    def __init__(self, conn: Connection) -> None:
        self.conn, self.lock = conn, threading.Lock()
        self._items: deque[tuple[str, dict[str, Any], bytes]] = deque()
        self._status: dict[str, Any] | None = None
        self.gone = False
        threading.Thread(target=self._every_flush, name="outbox", daemon=True).start()

    def publish(self, kind: str, data: dict[str, Any]) -> None:
        self._items.append((kind, data, sse(kind, data)))

    def status(self, status: dict[str, Any]) -> None:
        self._status = status

    def send(self, message: object) -> None:
        """One message, after every item before it; nothing once the service is gone."""
        with self.lock:
            self._flush()
            self._send(message)

    def _every_flush(self) -> None:
        while True:
            time.sleep(FLUSH_S)
            with self.lock:
                self._flush()

    def _flush(self) -> None:
        items = [self._items.popleft() for _ in range(len(self._items))]
        status, self._status = self._status, None
        if items or status is not None:
            text = b"".join(text for _, _, text in items)
            self._send(Items(text, [(kind, data) for kind, data, _ in items], status))

    def _send(self, message: object) -> None:
        if self.gone:
            return
        try:
            self.conn.send(message)
        except OSError:
            self.gone = True   # the test goes on to its safe stop: the main thread has seen the EOF


def _sendable(exc: Exception) -> Exception:
    """The error as the service can raise it again (an OSError stays one: the service answers 503)."""
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:
        return (OSError if isinstance(exc, OSError) else RuntimeError)(f"{type(exc).__name__}: {exc}")


class _Runner:
    """One test in a thread of the worker, as the service's manager ran it in one of its own."""

    def __init__(self, rig: Any, outbox: Outbox, asked: RunTest) -> None:
        self.rig, self.outbox, self.test = rig, outbox, None
        self.stop: StopTest | None = None   # an abort asked before the test existed
        self.answers: Queue[Go | Cancel] = Queue()
        self.asked = asked
        self.thread = threading.Thread(target=self._run, name="alpine-test")
        self.thread.start()

    def _run(self) -> None:
        from rig_daq.protocol import AlpineTest

        asked, began = self.asked, False
        try:
            with self.rig.open(asked.request, self.rig.faults(asked.faults, asked.request)) as session:
                self.outbox.send(Opened())
                if not isinstance(self.answers.get(), Go):   # the service gave up waiting: close the rig, start nothing
                    self.outbox.send(Cancelled())
                    return
                meta = {**session.meta, **({"started_by": asked.started_by} if asked.started_by else {}),
                        **({"plan": asked.plan} if asked.plan else {})}
                test = AlpineTest(session.io, asked.request, asked.data_dir, broadcaster=self.outbox,
                                  progress=self.outbox.status, meta=meta, hooks=session.hooks, store=asked.store)
                self.test, began = test, True
                if self.stop is not None:
                    test.abort(self.stop.reason, by=self.stop.by)
                self.outbox.send(Started(dict(test.folder.meta), test.limits, str(test.folder.path), test.status()))
                test.run()
                final = test.status()
            self.outbox.send(Done(final))
        except Exception as exc:
            if began:
                traceback.print_exc()
            self.outbox.send(Failed(_sendable(exc), began))

    def abort(self, stop: StopTest) -> None:
        self.stop = stop
        if self.test is not None:
            self.test.abort(stop.reason, by=stop.by)
        else:
            self.answers.put(Cancel())


def as_batch_job(kind: str, options: dict[str, Any]) -> bool:
    """Linux: a simulated test faster than real time runs as a batch job (SCHED_BATCH), and so do the
    simulator's processes it starts. It is CPU-bound work that need not preempt the service when it
    wakes, so the service's answers and streams no longer wait behind it on a full machine
    (bench/api.py). Its share of the CPU is unchanged (nice stays 0). The lab's rig, and a simulator
    at real-time pace, keep the normal policy: there the acquisition is what must not wait.
    Whether the policy was set."""
    speed = options.get("speed")
    if kind != "sim" or (speed is not None and speed <= 1.0) or not hasattr(os, "sched_setscheduler"):
        return False
    tasks = Path("/proc/self/task")   # every thread so far (a library's too); later ones inherit it
    try:
        for thread in (int(task.name) for task in tasks.iterdir()) if tasks.is_dir() else (0,):
            os.sched_setscheduler(thread, os.SCHED_BATCH, os.sched_param(0))
    except OSError:
        return False
    return True


def main() -> None:
    """`python -m rig_daq.service.worker FD`, where there is no fork server."""
    serve(Connection(int(sys.argv[1])))


def serve(conn: Connection) -> None:
    """Open the rig the service names, then run its tests one at a time until the service is gone."""
    from rig_daq.rig import make_rig

    # systemd's stop signals every process of the unit: the worker's test is stopped by the service
    # (an abort, or its connection's end), never cut short by a signal of its own
    for stop in (signal.SIGINT, signal.SIGTERM):
        signal.signal(stop, signal.SIG_IGN)
    opening: OpenRig = conn.recv()
    if opening.temp is not None:
        tempfile.tempdir = opening.temp
    as_batch_job(opening.kind, opening.options)   # before the worker starts threads and processes of its own
    rig = make_rig(opening.kind, opening.config, **opening.options)
    outbox = Outbox(conn)
    outbox.send(Ready())
    runner: _Runner | None = None
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):   # the service is gone
            outbox.gone = True
            if runner is not None and runner.thread.is_alive():
                runner.abort(StopTest(PARENT_GONE))   # the rig stops safely and the files are closed first
                runner.thread.join()
            if opening.temp is not None:   # the service's folder for this worker: a service gone cannot remove it
                shutil.rmtree(opening.temp, ignore_errors=True)
            return
        match message:
            case RunTest():
                if runner is not None:
                    runner.thread.join()
                runner = _Runner(rig, outbox, message)
            case Go() | Cancel() if runner is not None:
                runner.answers.put(message)
            case StopTest() if runner is not None:
                runner.abort(message)


if __name__ == "__main__":
    main()

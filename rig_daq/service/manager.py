"""One test at a time, on a background thread: start, watch, abort, and the runs on disk."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

from rig_daq.config import RigConfig
from rig_daq.live import Broadcaster
from rig_daq.live_history import from_run_folder
from rig_daq.prediction import expected
from rig_daq.protocol import TestRequest, validate
from rig_daq.protocol.phases import SET_UP_S
from rig_daq.rig import checked, make_rig
from rig_daq.runfolder import LOCK, RESERVE, list_runs, read_run, recover_interrupted
from rig_daq.schema import units
from rig_daq.store import note_in_events, settle, sync

from .users import User
from .worker import RemoteTest, Worker, WorkerGone

# the readings /rig shows, each with its unit from the run folder's schema
READINGS = ("speed_kmh", "axle_force_n", "driving_power_w", "braking_power_w", "shoe_c", "beam_c", "tyre_avg_c",
            "tyre_max_c", "rim_c")
UNITS = {key: units()[key] for key in READINGS}
MAX_NAME_BYTES = 255   # the longest file name Linux and Windows allow: a longer run id is no run


class Busy(RuntimeError):
    """A test is already running."""


class _Start:
    """One start's hand-over between the request and the test thread: the run, or why not."""

    def __init__(self) -> None:
        self.ready, self.lock = threading.Event(), threading.Lock()
        self.meta: dict[str, Any] | None = None
        self.error: Exception | None = None
        self.cancelled = self.going = False

    def cancel(self) -> bool:
        """Give up waiting; False when the test began meanwhile (its run is then the answer)."""
        with self.lock:
            if not self.going and self.meta is None and self.error is None:
                self.cancelled = True
            return self.cancelled


class RunManager:
    start_timeout_s = 60.0   # a start waits this long for the rig to open
    def __init__(self, config: RigConfig, data_dir: str | Path, sim: bool, speed: float | None = None,
                 config_path: str | None = None) -> None:
        self.config = config
        # the tests run in a worker process (rig_daq.service.worker); this rig only checks requests
        self._rig_spec = ("sim", config, {"speed": speed, "process": True}) if sim else \
            ("lab", config, {"config_path": config_path})
        self.rig = make_rig(*self._rig_spec[:2], **self._rig_spec[2])
        self._worker: Worker | None = None
        self.data_dir = Path(data_dir)
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self.sim = sim
        self.speed = speed
        self.broadcaster = Broadcaster(keep=True)   # every item of the run: late subscribers get it all
        self.store = config.store.path
        self.interrupted = self._mark_interrupted()
        self.sync_problems: list[str] = []
        self._sync_lock = threading.Lock()
        threading.Thread(target=self.sync_store, name="store-sync", daemon=True).start()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self.test: RemoteTest | None = None
        self.error: str | None = None
        self._latest: dict[str, tuple[float, float]] = {}   # reading: (value, wall time)
        self._series: dict[tuple[str, int], dict[str, Any]] = {}   # finished runs' plot series

    # -- runs ---------------------------------------------------------------------------------
    def start(self, request: TestRequest, faults: list[str] | None = None, by: User | None = None) -> dict[str, Any]:
        """Validate, open the rig and start the test; RequestError / Busy / OSError otherwise. A rig
        that does not open within ``start_timeout_s`` is a TimeoutError, and nothing starts later.
        ``faults``: drills KIND@WHEN on the simulator (plc_sim.drills)."""
        checked(self.rig, request, faults or [], self.config.protocol)
        with self._lock:
            if self.active:
                test = self.test
                raise Busy(f"run {test.folder.meta['id']} is in progress; one test at a time" if test is not None
                           else "the rig is still busy with the start before (opening or closing)")
            start = _Start()
            self.test = None
            started_by = None if by is None else by.label
            self._thread = threading.Thread(target=self._run, args=(request, faults or [], start, started_by),
                                            name="alpine-test", daemon=True)
            self._thread.start()
        if not start.ready.wait(timeout=self.start_timeout_s) and start.cancel():
            raise TimeoutError(f"the rig did not open within {self.start_timeout_s:g} s; nothing was started")
        start.ready.wait()   # the rig opened in time: the test's first answer is on its way
        if start.error is not None:
            raise start.error
        assert start.meta is not None
        return start.meta

    def _worker_ready(self) -> Worker:
        if self._worker is None or not self._worker.alive():
            self._worker = Worker(self._rig_spec)
        return self._worker

    def _run(self, request: TestRequest, faults: list[str], start: _Start, started_by: str | None = None) -> None:
        """Supervise one test in the worker process: hand its items to the streams, its status to /rig."""
        began = False
        try:
            worker = self._worker_ready()
            worker.send(("run", request, faults, str(self.data_dir), self.store, started_by))
            while True:
                message = worker.receive()
                kind = message[0]
                if kind == "items":
                    _, text, items, status = message
                    self.broadcaster.relay(text, items)
                    if status is not None:
                        self._status(status)
                elif kind == "opened":
                    with start.lock:   # the caller gave up waiting: the worker closes the rig, starts nothing
                        going = not start.cancelled
                        start.going = going
                    if going:
                        self.broadcaster.reset()
                    worker.send(("go",) if going else ("cancel",))
                elif kind == "started":
                    _, meta, limits, path, status = message
                    self.test = RemoteTest(worker, meta, limits, path, status)
                    began = True
                    start.meta = dict(meta)
                    start.ready.set()
                elif kind == "done":
                    self._status(message[1])
                    break
                elif kind == "cancelled":
                    return
                elif kind == "failed":
                    _, exc, began = message
                    raise exc
            self.sync_store()   # what an earlier outage left unpublished goes now too
        except Exception as exc:  # reported to the caller, or kept for /rig if the test had started
            self.error = f"{type(exc).__name__}: {exc}"
            if isinstance(exc, WorkerGone):   # its run, if any, is marked interrupted now, not at the next start
                self.close()
                for run in self._mark_interrupted():
                    if began and run["id"] == self.test.folder.meta["id"]:
                        self.broadcaster.publish("end", run)   # its open streams end, as they would have
            with start.lock:
                if not began:
                    start.error = exc
            start.ready.set()

    def _mark_interrupted(self) -> list[dict[str, Any]]:
        """Runs left "running" by a process that is gone: marked interrupted, and settled."""
        runs = recover_interrupted(self.data_dir)
        for run in runs:
            settle(self.data_dir / run["id"], None, note_in_events(self.data_dir / run["id"]))
        return runs

    def _status(self, status: dict[str, Any]) -> None:
        if self.test is not None:
            self.test.update(status)
        self._remember(status)

    def close(self) -> None:
        """End the worker process (after shutdown: a test still running there stops safely first)."""
        worker, self._worker = self._worker, None
        if worker is not None:
            worker.close(timeout_s=300.0)

    def sync_store(self) -> None:
        """Publish every finished run the store lacks (at start and after each run); problems kept for /health."""
        if self.store is None:
            return
        with self._sync_lock:
            try:
                _, self.sync_problems = sync(self.data_dir, self.store)
            except OSError as exc:
                self.sync_problems = [f"the store {self.store}: {exc}"]

    def catalog_roots(self) -> list[Path]:
        """What the catalog reads: the data folder, and the lab's store when there is one."""
        return [self.data_dir] + ([self.store] if self.store is not None and self.store.is_dir() else [])

    def _remember(self, status: dict[str, Any]) -> None:
        """The readings as the test last had them; one it no longer knows (braking power while
        stopping, the PLC's values during an outage) is dropped, not kept at its old value."""
        now = time.monotonic()
        for key in UNITS:
            if status.get(key) is not None:
                self._latest[key] = (status[key], now)
            else:
                self._latest.pop(key, None)

    @property
    def active(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def abort(self, run_id: str, by: User | None = None) -> dict[str, Any] | None:
        """Safe stop now (reason "operator"); idempotent. None when there is no such run. ``by``: the
        signed-in user who asked."""
        test = self.test
        if test is not None and test.folder.meta["id"] == run_id and self.active:
            test.abort("operator", by=None if by is None else by.label)
            return {**dict(test.folder.meta), "abort_requested": True}
        folder = self.folder(run_id)
        return None if folder is None else read_run(folder)

    def folder(self, run_id: str) -> Path | None:
        """The folder of run ``run_id``: in this rig's data folder, else in the lab's store
        (STORE/rig=<name>/<id>; ``RIG/ID`` names the rig where two have the same id). None if neither has it."""
        if not run_id or run_id.startswith(".") or any(c in run_id for c in "*?[]\\\0") or run_id.count("/") > 1:
            return None
        rig, _, name = run_id.rpartition("/")
        if len(name.encode("utf-8", "replace")) > MAX_NAME_BYTES or len(rig) > MAX_NAME_BYTES:
            return None   # no file system has such a name: no such run (not the OS's "File name too long")
        try:
            if not rig and (self.data_dir / name).is_dir():
                return self.data_dir / name
            if self.store is None or not name or name.startswith(".") or rig.startswith("."):
                return None
            found = sorted(p for p in self.store.glob(f"rig={rig or '*'}/{name}") if p.is_dir())
        except (OSError, ValueError):   # a name the file system refuses (a lone surrogate, …): no such run
            return None
        return found[0] if found else None

    def run(self, run_id: str) -> dict[str, Any] | None:
        folder = self.folder(run_id)
        if folder is None:
            return None
        meta = read_run(folder)
        if meta is None:
            return None
        test = self.test
        if test is not None and test.folder.meta["id"] == run_id and self.active:
            meta["progress"] = test.status()
        return meta

    def runs(self) -> list[dict[str, Any]]:
        return [self.run(r["id"]) or r for r in list_runs(self.data_dir) if "id" in r]

    def file(self, run_id: str, name: str) -> Path | None:
        """A file inside the run folder, never outside it."""
        if self.run(run_id) is None:
            return None
        folder = self.folder(run_id).resolve()
        try:
            path = (folder / name).resolve()
            if folder not in path.parents or not path.is_file():
                return None
        except (OSError, ValueError):   # too long a name, a NUL: not a file of the run
            return None
        return path

    def files(self, run_id: str) -> list[dict[str, Any]] | None:
        """Every file of a run (camera exports included), with its size; None when there is no such run."""
        if self.run(run_id) is None:
            return None
        folder = self.folder(run_id)
        return [{"name": p.relative_to(folder).as_posix(), "bytes": p.stat().st_size}
                for p in sorted(folder.rglob("*"))
                if p.is_file() and not p.is_symlink() and p.name not in (LOCK, RESERVE)]

    def series(self, run_id: str, points: int) -> dict[str, Any] | None:
        """A run's plot series from its files, thinned to ``points`` (a finished run's is kept)."""
        meta = self.run(run_id)
        if meta is None:
            return None
        key = (run_id, points)
        if key in self._series:
            return self._series[key]
        view = {"run": meta, **from_run_folder(self.folder(run_id), points)}
        if meta.get("outcome") != "running":
            if len(self._series) > 16:
                self._series.clear()
            self._series[key] = view
        return view

    def rig_state(self) -> dict[str, Any]:
        test = self.test
        now = time.monotonic()
        running = test is not None and self.active
        readings = {k: {"value": v, "unit": UNITS[k], "age_s": round(now - at, 3)}
                    for k, (v, at) in self._latest.items()} if running else {}   # idle: nothing is read
        p = self.config.protocol
        limits = (test.limits.brake_c, test.limits.tyre_c) if running else (p.brake_limit_c, p.tyre_limit_c)
        status = test.status() if running else None
        return {
            "state": "running" if self.active else "idle",
            "phase": test.phase.value if test is not None else "idle",
            "run_id": test.folder.meta["id"] if test is not None else None,
            "simulated": self.sim, "clock": {"simulated": self.sim, "speed": self.speed},
            "readings": readings, "last_error": self.error,
            "plc_link": status["plc_link"] if status else None,
            "t_s": status["t_s"] if status else None, "phase_t_s": status["phase_t_s"] if status else None,
            "durations_h": test.folder.meta["durations_h"] if running else None, "set_up_s": SET_UP_S,
            "limits": {"brake_c": limits[0], "tyre_c": limits[1]},
            "prediction": test.prediction if running else None,
        }

    def expected(self, request: TestRequest) -> dict[str, Any]:
        """What the thermal model expects of this test before it starts (not a safety function)."""
        filled, limits = validate(request, self.config.protocol)
        return expected(filled.wheel, filled.braking_power_w, filled.braking_h,
                        {"shoe": limits.brake_c, "tyre": limits.tyre_c})

    def shutdown(self, reason: str, timeout_s: float = 300.0) -> dict[str, Any] | None:
        """Stop a running test safely before the service goes; its final run.json, or None."""
        test = self.test
        if test is None or not self.active:
            return None
        test.abort(reason)
        self.wait(timeout_s)
        return read_run(test.folder.path)

    def wait(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)


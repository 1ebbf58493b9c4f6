"""The supervisor of the test: one at a time, in the worker process (rig_daq.service.worker), on a
thread of the service that relays its items to the streams and its status to /rig; start, abort and
the safe stop when the service goes. The runs on disk are the library's (rig_daq.service.library)."""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path
from typing import Any

from rig_daq.config import RIG_OPEN_TIMEOUT_S, RigConfig
from rig_daq.live import Broadcaster
from rig_daq.notify import RunWarnings, outbox_of, tell_ended
from rig_daq.notify.sender import Sender, drain
from rig_daq.plan import list_plans
from rig_daq.plan.finish import after_test
from rig_daq.prediction import expected
from rig_daq.protocol import TestRequest, validate
from rig_daq.protocol.phases import MANUAL_ABORT, SET_UP_S
from rig_daq.rig import checked, make_rig
from rig_daq.schema import Person, RunMeta, units

from .library import RunLibrary, run_json
from .messages import Cancel, Cancelled, Done, Failed, Go, Items, Opened, OpenRig, RunTest, Started
from .users import User
from .worker import RemoteTest, Worker, WorkerGone

# the readings /rig shows, each with its unit from the run folder's schema
READINGS = ("speed_kmh", "axle_force_n", "driving_power_w", "braking_power_w", "shoe_c", "beam_c", "tyre_avg_c",
            "tyre_max_c", "rim_c")
UNITS = {key: units()[key] for key in READINGS}
log = logging.getLogger(__name__)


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
    start_timeout_s = RIG_OPEN_TIMEOUT_S   # a start waits this long for the rig to open

    def __init__(self, config: RigConfig, data_dir: str | Path, sim: bool, speed: float | None = None,
                 config_path: str | None = None, plant: str = "lumped") -> None:
        """``plant``: the simulator's thermal physics (SimRig)."""
        self.config = config
        # the tests run in a worker process (rig_daq.service.worker); this rig only checks requests
        self._rig_spec = OpenRig("sim", config, {"speed": speed, "process": True, "plant": plant}) if sim else \
            OpenRig("lab", config, {"config_path": config_path})
        self.rig = make_rig(self._rig_spec.kind, config, **self._rig_spec.options)
        self._worker: Worker | None = None
        self.library = library = RunLibrary(data_dir, config.store.path)
        self.data_dir, self.store = library.data_dir, library.store
        self.sim = sim
        self.speed = speed
        self.plant = plant if sim else None
        self.broadcaster = Broadcaster(keep=True)   # every item of the run: late subscribers get it all
        self.outbox = outbox_of(self.data_dir, config)
        self.sender = Sender(self.outbox, config.notify).start() if config.notify.targets else None
        self.warn = RunWarnings(self.data_dir, config)
        self.interrupted = library.mark_interrupted()
        for run in self.interrupted:
            self._tell(run)
        threading.Thread(target=library.sync_store, name="store-sync", daemon=True).start()
        for plan in list_plans(self.data_dir):   # a plan done while no fit could be made (a stop mid-fit)
            self.plan_after(plan.name)
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self.test: RemoteTest | None = None
        self.error: str | None = None
        self._latest: dict[str, tuple[float, float]] = {}   # reading: (value, wall time)

    # -- the test -----------------------------------------------------------------------------
    def start(self, request: TestRequest, faults: list[str] | None = None, by: User | None = None,
              plan: dict[str, Any] | None = None) -> dict[str, Any]:
        """Validate, open the rig and start the test; RequestError / Busy / OSError otherwise. A rig
        that does not open within ``start_timeout_s`` is a TimeoutError, and nothing starts later.
        ``faults``: drills KIND@WHEN on the simulator (plc_sim.drills); ``plan``: run.json's plan key."""
        checked(self.rig, request, faults or [], self.config.protocol)
        with self._lock:
            self.check_idle()
            start = _Start()
            self.test = None
            started_by = None if by is None else Person(by.name, by.role)
            self._thread = threading.Thread(target=self._run, args=(request, faults or [], start, started_by, plan),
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

    def _run(self, request: TestRequest, faults: list[str], start: _Start, started_by: Person | None = None,
             plan: dict[str, Any] | None = None) -> None:
        """Supervise one test in the worker process: hand its items to the streams, its status to /rig."""
        began = False
        try:
            worker = self._worker_ready()
            worker.send(RunTest(request, faults, str(self.data_dir), self.store, started_by, plan))
            while True:
                match worker.receive():
                    case Items(text=text, items=items, status=status):
                        self.broadcaster.relay(text, items)
                        if status is not None:
                            self._status(status)
                    case Opened():
                        with start.lock:   # the caller gave up waiting: the worker closes the rig, starts nothing
                            going = not start.cancelled
                            start.going = going
                        if going:
                            self.broadcaster.reset()
                        worker.send(Go() if going else Cancel())
                    case Started(meta=meta, limits=limits, path=path, status=status):
                        self.test = RemoteTest(worker, meta, limits, path, status)
                        began = True
                        start.meta = dict(meta)
                        start.ready.set()
                    case Done(status=status):
                        self._status(status)
                        self._tell(self.test.folder.meta["id"] if self.test is not None else None)
                        break
                    case Cancelled():
                        return
                    case Failed(error=error, began=began):
                        raise error
            self.library.sync_store()   # what an earlier outage left unpublished goes now too
            if plan is not None:
                self.plan_after(plan["name"])
        except Exception as exc:  # reported to the caller, or kept for /rig if the test had started
            self.error = f"{type(exc).__name__}: {exc}"
            if isinstance(exc, WorkerGone):   # its run, if any, is marked interrupted now, not at the next start
                self._end_worker()
                for run in self.library.mark_interrupted():
                    self._tell(run)
                    if began and run.id == self.test.folder.meta["id"]:
                        self.broadcaster.publish("end", run.as_json())   # its open streams end, as they would have
            with start.lock:
                if not began:
                    start.error = exc
            start.ready.set()

    def plan_after(self, name: str) -> None:
        """After a plan's test: the plan file to the store, and its fit once the last cell is done, in a
        process of its own at low priority (plan.finish), waited on by a thread that is not the test's."""
        def finish() -> None:
            try:
                after_test(self.data_dir, name, self.config, say=log.info)
            except Exception as exc:   # the plan's report can be made again; the rig must not care
                log.warning("plan %s: the fit at its end failed: %s", name, exc)
        threading.Thread(target=finish, name=f"plan-{name}", daemon=True).start()

    def _tell(self, run: RunMeta | str | None) -> None:
        """The word that a run ended, into the outbox (``run``: its RunMeta, or its id); never raises."""
        try:
            if isinstance(run, str):
                meta = self.library.run(run)
                run = None if meta is None else RunMeta.from_json(meta)
            if run is not None and run.outcome != "running":
                tell_ended(self.data_dir, self.config, run)
        except Exception as exc:   # a full disk, a bad folder: the test's own records matter more
            log.warning("notification of run %s not queued: %s", getattr(run, "id", run), exc)

    def _status(self, status: dict[str, Any]) -> None:
        if self.test is not None:
            self.test.update(status)
            test = self.test
            self.warn(status, lambda: test.folder.meta)   # never raises
        self._remember(status)

    def close(self) -> None:
        """The service is going: end the worker process (after shutdown: a test still running there
        stops safely first), then the sender, once what is due is tried (the rest waits in the outbox)."""
        self._end_worker()
        if self.sender is not None:
            self.sender.stop()
            drain(self.outbox, self.config.notify, within_s=2 * self.config.notify.smtp.timeout_s)

    def _end_worker(self) -> None:
        worker, self._worker = self._worker, None
        if worker is not None:
            worker.close(timeout_s=300.0)

    def _remember(self, status: dict[str, Any]) -> None:
        """The readings as the test last had them; one it no longer knows (braking power while
        stopping, the PLC's values during an outage) is dropped, not kept at its old value."""
        now = time.monotonic()
        for key in UNITS:
            if status.get(key) is not None:
                self._latest[key] = (status[key], now)
            else:
                self._latest.pop(key, None)

    def check_idle(self) -> None:
        """Busy while a test runs, or while the rig opens or closes for one."""
        if self.active:
            test = self.test
            raise Busy(f"run {test.folder.meta['id']} is in progress; one test at a time" if test is not None
                       else "the rig is still busy with the start before (opening or closing)")

    @property
    def active(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _live(self, run_id: str) -> RemoteTest | None:
        test = self.test
        return test if test is not None and test.folder.meta["id"] == run_id and self.active else None

    def abort(self, run_id: str, by: User | None = None) -> dict[str, Any] | None:
        """Safe stop now (reason MANUAL_ABORT); idempotent. None when there is no such run. ``by``: the
        signed-in user who asked."""
        test = self._live(run_id)
        if test is not None:
            test.abort(MANUAL_ABORT, by=None if by is None else Person(by.name, by.role))
            return {**dict(test.folder.meta), "abort_requested": True}
        return self.library.run(run_id)

    # -- the runs, with the live one's progress --------------------------------------------------
    def run(self, run_id: str) -> dict[str, Any] | None:
        meta = self.library.run(run_id)
        test = self._live(run_id)
        if meta is not None and test is not None:
            meta["progress"] = test.status()
        return meta

    def runs(self) -> list[dict[str, Any]]:
        return [self.run(r["id"]) or r for r in self.library.runs()]

    def series(self, run_id: str, points: int) -> dict[str, Any] | None:
        """A run's plot series from its files, thinned to ``points``; None when there is no such run."""
        meta = self.run(run_id)
        return None if meta is None else self.library.series(run_id, points, meta)

    def catalog_roots(self) -> list[Path]:
        return self.library.catalog_roots()

    @property
    def sync_problems(self) -> list[str]:
        return self.library.sync_problems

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
            "simulated": self.sim, "clock": {"simulated": self.sim, "speed": self.speed, "plant": self.plant},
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
        return run_json(test.folder.path)

    def wait(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)

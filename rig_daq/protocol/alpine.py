"""The alpine-braking test (spec §2) from checks to safe stop: the sequence, on the one clock.

It reads top to bottom in `_sequence`: checks → loading → spin-up → free-roll → braking. The
devices are sampled by the acquisition loop (`rig_daq.acquisition`: sample → record → publish →
check), whose safety table (`safety.py`) decides the aborts; the test adds what only it knows to
the PLC's rows (phase, braking power), watches the free roll's losses and the model's estimate.
A trip raises `Abort`, and `run` then stops the rig safely (brake released, power setpoint back
to free-roll, speed down, load down) and records the reason.
"""

from __future__ import annotations

import gc
import math
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from drivers.camera.regions import camera_geometry
from drivers.s7 import PlcError
from rig_daq import __version__
from rig_daq.acquisition import Acquisition, RigIO, devices
from rig_daq.acquisition.devices import provided
from rig_daq.config import ProtocolConfig
from rig_daq.live import Broadcaster
from rig_daq.prediction import Predictor
from rig_daq.runfolder import RunFolder
from rig_daq.runlog import library_log
from rig_daq.schema import Durations, Person, RunMeta, Setpoints
from rig_daq.store import note_in_events, settle
from rig_daq.thermal import DEFAULT_AMBIENT_C

from .checks import start_up_checks
from .disk import DiskWatch
from .losses import LOSS_FIT_SKIP_S, LossFit, free_roll_losses_w
from .phases import MANUAL_ABORT, NEXT, SET_UP_S, Phase
from .request import TestRequest, validate
from .safety import Abort, Safety, safety_table

PREDICT_EVERY_S = 60.0   # the model's estimate of the limits, recomputed this often while braking
Hook = Callable[["AlpineTest"], None]


def safe_stop_steps(p: ProtocolConfig) -> tuple[tuple[str, Callable[[dict], bool], float], ...]:
    """The safe stop's steps: what is done, how it is confirmed on DB12, how long that may take (s)."""
    return (("brake released", lambda m: m["braking_pressure_bar"] < p.released_pressure_bar, p.release_timeout_s),
            ("wheel stopped", lambda m: m["speed_kmh"] < p.stopped_speed_kmh, p.stop_timeout_s),
            ("axle unloaded", lambda m: m["axle_force_n"] < p.unloaded_force_n, p.unload_timeout_s))


def _unused_id(data_dir: Path, run_id: str) -> str:
    """``run_id``, else ``run_id-2``, ``-3``…: the id is stamped to the second, and a test can end within
    the second it started (refused by its start-up checks, aborted at once) with the next one started."""
    n, free = 1, run_id
    while (data_dir / free).exists():
        n += 1
        free = f"{run_id}-{n}"
    return free


class AlpineTest:
    """One test run. `run()` returns the final run.json content."""

    def __init__(self, io: RigIO, request: TestRequest, data_dir: str | Path, *,
                 broadcaster: Broadcaster | None = None, progress: Callable[[dict], None] | None = None,
                 run_id: str | None = None, meta: dict[str, Any] | None = None, hooks: Iterable[Hook] = (),
                 store: str | Path | None = None) -> None:
        """``hooks`` are called with the test every simulated second (fault drills); ``store``: the lab's
        store the finished run is published to (its Parquet twins are made in any case)."""
        self.store = None if store is None else Path(store)
        self.io, self.clock, self.config = io, io.clock, io.config
        self.protocol = io.config.protocol
        self.request, self.limits = validate(request, self.protocol)   # RequestError: nothing created
        self.broadcaster = broadcaster or Broadcaster()
        self.progress = progress
        self.tell: Callable[[float, str, str], None] | None = None   # each event as it is written (the terminal)
        self.hooks = list(hooks)
        rig = io.config.rig.resolved
        run_id = run_id or _unused_id(Path(data_dir), f"{datetime.now(UTC):%Y%m%dT%H%M%SZ}-{rig}-{request.wheel}-"
                                                     f"{request.braking_power_w:g}W")
        r = self.request
        self.folder = RunFolder.create(data_dir, RunMeta(
            id=run_id, rig=rig, lab=io.config.rig.lab or None, operator=r.operator, specimen=r.specimen,
            notes=r.notes, wheel=r.wheel,
            setpoints=Setpoints(speed_kmh=self.protocol.speed_kmh, axle_force_n=self.protocol.axle_force_n,
                                braking_power_w=r.braking_power_w),
            durations_h=Durations(free_roll=r.free_roll_h, braking=r.braking_h), limits=self.limits,
            camera=camera_geometry(io.config.camera), calibration=io.config.calibration.recorded() or None,
            software_version=__version__, phase=Phase.IDLE.value, **(meta or {})))
        self.folder.on_event = self._tell_event
        if self.folder.record.started_by is not None:
            self.folder.event(0.0, "operator", f"started by {self.folder.record.started_by.label}")
        if self.folder.record.plan:
            plan = self.folder.record.plan
            self.folder.event(0.0, "info", f"plan {plan['name']}: cell {plan['cell']} of {plan['cells']} "
                                           f"({plan['wheel']} at {plan['power_w']:g} W, repeat {plan['repeat']})")
        for due in io.config.calibration.due(datetime.now(UTC).date()):   # a test is not refused for it: said
            self.folder.event(0.0, "warning", due)
        if self.limits.raised:
            self.folder.event(0.0, "info", f"limits raised above the protocol's: brake {self.limits.brake_c:g} °C, "
                                           f"tyre {self.limits.tyre_c:g} °C; reason: {self.limits.override}")
        self.safety = Safety(safety_table(self.protocol, self.limits, self.config.camera.interval_s),
                             provided())
        self.safe_stop = safe_stop_steps(self.protocol)
        self.safe_stop_max_s = sum(timeout for _, _, timeout in self.safe_stop)
        self.phase = Phase.IDLE
        self.phase_started = 0.0
        self.t0 = self.clock.now()
        self.acquisition = loop = Acquisition(self.clock, self.folder, self.safety, self.broadcaster,
                                              devices(io, self.t0), self.t0)
        self.thermocouples, self.plc_device, self.camera = (loop.device(f) for f in ("thermocouples.csv", "plc.csv",
                                                                                      "thermal.csv"))
        loop.derive["plc.csv"] = [self._derive_plc]
        loop.observe["plc.csv"] = [self._observe_plc]
        loop.every_second.append(self._every_second)
        self.stopping = False
        self.settled: str | None = None
        self.free_roll_power_w: float | None = None
        self._free_roll_window: deque[tuple[float, float]] = deque()
        self._loss_fit = LossFit()
        self._loss_slope_w_per_c = 0.0
        self._loss_reference_c: float | None = None
        self._requested_abort: str | None = None
        self._aborted_by: Person | None = None
        self.prediction: dict[str, Any] | None = None
        self.disk_watch: DiskWatch | None = None   # from the checks on
        self._predictor: Predictor | None = None
        self._predicted_at = -math.inf
        self._braking_powers: deque[float] = deque(maxlen=60)   # the last minute of braking power

    # -- the sequence -------------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        # what exists now (modules, drivers, the run's objects) lives to the end of the test: frozen,
        # a full collection no longer walks it (65 ms in the simulator's scan loop: a reaction's delay).
        # The young garbage is collected first; not the old (a full collection walks the whole heap: 0.17 s
        # in a test suite's worker, each test), whose cycles, at most what an earlier test left in a
        # service, are the collector's again when this test ends
        gc.collect(1)
        gc.freeze()
        try:
            with library_log(self.folder.path):   # the libraries' own warnings: run.log, not the terminal
                meta = self._run()
        finally:
            gc.unfreeze()   # this test's objects collectable again once it is gone (a service runs many)
        # never raises (store.publish): None when settled (published, with a store), else what went wrong
        self.settled = settle(self.folder.path, self.store, note_in_events(self.folder.path))
        self.broadcaster.publish("end", meta)
        return meta

    def _run(self) -> dict[str, Any]:
        outcome, reason, at = "completed", None, None
        try:
            self._sequence()
        except Abort as stop:
            outcome, reason, at = "aborted", stop.reason, self.t
            self.folder.event(self.t, stop.kind, f"abort: {stop.reason}")
        except KeyboardInterrupt:
            outcome, reason, at = "aborted", "operator interrupt", self.t
            self.folder.event(self.t, "operator", "abort: operator interrupt")
        except Exception as exc:   # a software fault (the simulator gone, a bug): still stop and close the files
            outcome, reason, at = "aborted", f"software error: {type(exc).__name__}: {exc}", self.t
            self.folder.event(self.t, "fault", f"abort: {reason}")
        self.folder.release_reserve()   # the test is ending: the final records go into the space held back

        try:
            self._safe_stop()
        except Exception as exc:
            self.folder.event(self.t, "fault", f"safe stop interrupted ({type(exc).__name__}: {exc}); the PLC's "
                                               "heartbeat watchdog releases the brake and drops the load")
        self._enter(Phase.DONE if outcome == "completed" else Phase.ABORTED)
        return self.folder.finish(outcome, reason, at)

    def _tell_event(self, t_s: float, kind: str, message: str) -> None:
        if kind != "phase":   # phase changes have their own item
            self.broadcaster.publish("event", {"t_s": round(t_s, 3), "kind": kind, "message": message})
        if self.tell is not None:
            self.tell(t_s, kind, message)

    def abort(self, reason: str = MANUAL_ABORT, by: Person | None = None) -> None:
        """Ask a running test to stop safely (from another thread); acted on within a second.
        ``by``: the person who asked (run.json's aborted_by, and an event)."""
        if by is not None and self._requested_abort is None and not self.stopping:
            self._aborted_by = by
        self._requested_abort = reason

    def _sequence(self) -> None:
        p, plc = self.protocol, self.io.plc
        self._enter(Phase.CHECKS)
        planned_s = (self.request.free_roll_h + self.request.braking_h) * 3600
        checked = start_up_checks(self.acquisition, self.io, p, planned_s, self.safe_stop_max_s,
                                  self.request.wheel, self.request.allow_warm_start)
        if checked.warm_start:
            self.folder.save(warm_start=checked.warm_start)
        self.arm_disk(checked.reserve_mb)
        # the test's planned end: now, the load and spin-up's few minutes, the free roll and the braking
        self.disk_watch = DiskWatch(self.folder, checked.reserve_mb, self.t + SET_UP_S + planned_s,
                                    self.config.camera.interval_s, self.t0)
        self._enter(Phase.LOADING)
        plc.write_setpoints(axle_force_n=p.axle_force_n, speed_kmh=0.0, driving_power_w=0.0)
        plc.write_commands(load_on=True, brake_loop_on=False)
        self._hold_until(lambda m: abs(m["axle_force_n"] - p.axle_force_n) <= p.load_tolerance_pct / 100 *
                         p.axle_force_n, f"axle load {p.axle_force_n:g} N ± {p.load_tolerance_pct:g} %")
        self._enter(Phase.SPIN_UP)
        plc.write_setpoints(speed_kmh=p.speed_kmh)
        plc.write_commands(drive_on=True)
        self._hold_until(lambda m: abs(m["speed_kmh"] - p.speed_kmh) <= p.speed_tolerance_kmh,
                         f"wheel speed {p.speed_kmh:g} km/h ± {p.speed_tolerance_kmh:g}")
        self._enter(Phase.FREE_ROLL)
        self._run_for(self.request.free_roll_h * 3600)
        # never empty: the free roll lasts longer than the PLC monitor lets the PLC stay silent (request.py)
        self.free_roll_power_w = sum(v for _, v in self._free_roll_window) / len(self._free_roll_window)
        self._loss_slope_w_per_c = self._loss_fit.slope()
        self._loss_reference_c = self.thermal().get("tyre_avg_c")
        setpoint = self.free_roll_power_w + self.request.braking_power_w
        self.folder.save(setpoints=replace(self.folder.record.setpoints, driving_power_setpoint_w=round(setpoint, 2),
                                           free_roll_power_w=round(self.free_roll_power_w, 2)),
                         free_roll_losses={"w_per_tyre_c": round(self._loss_slope_w_per_c, 3),
                                           "reference_tyre_c": self._loss_reference_c,
                                           "samples": self._loss_fit.n})
        window_min = min(p.free_roll_average_min * 60, self.request.free_roll_h * 3600) / 60
        self.folder.event(self.t, "info", f"free-roll power {self.free_roll_power_w:.1f} W (mean of the last "
                                          f"{window_min:g} min); driving-power setpoint {setpoint:.1f} W")
        self._enter(Phase.BRAKING)
        plc.write_setpoints(driving_power_w=setpoint)
        plc.write_commands(brake_loop_on=True)
        self._start_predictions()
        self._run_for(self.request.braking_h * 3600)

    # -- the model's estimate (not a safety function: the monitors stop the test) --------------
    def _start_predictions(self) -> None:
        ambient = self.folder.record.ambient_c
        self._predictor = Predictor(self.request.wheel, {"shoe": self.limits.brake_c, "tyre": self.limits.tyre_c},
                                    DEFAULT_AMBIENT_C if ambient is None else ambient)
        self._predict(self.request.braking_power_w)
        if self.prediction is not None:
            self.folder.save(prediction_at_brake_on={k: v for k, v in self.prediction.items() if k != "curve"})

    def _predict(self, braking_power_w: float | None = None) -> None:
        tcs, thermal = self.thermocouples.readings, self.thermal()
        beam, shoe = tcs.get("beam"), tcs.get("shoe")
        if self._predictor is None or beam is None or shoe is None or not (beam.ok and shoe.ok) or not thermal:
            return
        if braking_power_w is None:
            if not self._braking_powers:
                return
            braking_power_w = sum(self._braking_powers) / len(self._braking_powers)
        state = self._predictor.state(beam.temperature_c, shoe.temperature_c, thermal["rim_c"], thermal["tyre_avg_c"])
        remaining = self.phase_started + self.request.braking_h * 3600 - self.t
        self.prediction = {"t_s": round(self.t, 1), **self._predictor.predict(state, braking_power_w, remaining)}
        self._predicted_at = self.t
        self.broadcaster.publish("prediction", self.prediction)

    def arm_disk(self, reserve_mb: float) -> None:
        """From the checks on: stop when less than the reserve is left beyond the space held back."""
        self.safety.monitor("disk", "free_mb").limit = reserve_mb

    # -- time passing -------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Test time (s since the start) on the one clock."""
        return self.acquisition.t

    @property
    def _tick_count(self) -> int:
        return self.acquisition.ticks_done

    @property
    def plc_measurement(self) -> dict[str, Any] | None:
        """DB12 as last read (None while the PLC does not answer)."""
        return self.plc_device.measurement

    def thermal(self) -> dict[str, Any]:
        """The camera's last statistics (empty before the first export)."""
        return self.camera.latest or {}

    def ticks(self, n: int) -> None:
        self.acquisition.ticks(n)

    def wait(self, done: Callable[[], bool], timeout_s: float) -> bool:
        return self.acquisition.wait(done, timeout_s)

    def _second(self) -> None:
        self.acquisition.ticks(self.acquisition.ticks_per_s)

    def _hold_until(self, ok: Callable[[dict], bool], what: str) -> None:
        """Tick until ``ok`` has held on the PLC's measurements for settle_s, or abort."""
        p = self.protocol
        held_since, end = None, self.t + p.reach_timeout_s
        while self.t < end:
            self._second()
            m = self.plc_measurement
            if m is not None and ok(m):
                held_since = self.t if held_since is None else held_since
                if self.t - held_since >= p.settle_s:
                    return
            else:
                held_since = None
        raise Abort(f"{what} not reached within {p.reach_timeout_s:g} s")

    def _run_for(self, seconds: float) -> None:
        loop, end = self.acquisition, self.phase_started + seconds - 1e-9
        while loop.t < end:
            loop.tick()

    def _enter(self, phase: Phase) -> None:
        if phase not in NEXT[self.phase] and phase is not self.phase:
            raise RuntimeError(f"no transition {self.phase.value} → {phase.value}")
        self.phase, self.phase_started = phase, self.t
        self.safety.enter(phase)
        self.folder.event(self.t, "phase", phase.value)
        self.folder.save(phase=phase.value)
        self.broadcaster.publish("phase", {"t_s": self.t, "phase": phase.value})

    def _every_second(self) -> None:
        for hook in self.hooks:
            hook(self)
        if self._requested_abort and not self.stopping:
            if self._aborted_by is not None:
                self.folder.save(aborted_by=self._aborted_by)
                self.folder.event(self.t, "operator", f"safe stop asked for by {self._aborted_by.label}")
            raise Abort(self._requested_abort, "operator")
        if self.disk_watch is not None and not self.stopping:
            latest = self.camera.latest
            self.disk_watch(self.t, self.folder.path / latest["file"] if latest and latest.get("file") else None)
        if self.progress is not None:
            self.progress(self.status())

    # -- what the test adds to the PLC's rows, and learns from them ------------------------------
    def _derive_plc(self, t: float, m: dict[str, Any]) -> None:
        free_roll = self.free_roll_losses_w() if self.phase is Phase.BRAKING else None
        m["braking_power_w"] = None if free_roll is None else m["driving_power_w"] - free_roll
        m["free_roll_power_w"] = free_roll
        m["phase"] = self.phase.value

    def _observe_plc(self, t: float, m: dict[str, Any]) -> None:
        if m["braking_power_w"] is not None:
            self._braking_powers.append(m["braking_power_w"])
            if t - self._predicted_at >= PREDICT_EVERY_S - 1e-9 and not self.stopping:
                self._predict()
        if self.phase is Phase.FREE_ROLL:
            tyre = self.thermal().get("tyre_avg_c")
            if tyre is not None and t - self.phase_started >= LOSS_FIT_SKIP_S:
                self._loss_fit.add(tyre, m["driving_power_w"])
            window = self._free_roll_window
            window.append((t, m["driving_power_w"]))
            while window and window[0][0] < t - self.protocol.free_roll_average_min * 60:
                window.popleft()

    # -- safe stop ------------------------------------------------------------------------------
    def _safe_stop(self) -> None:
        """Brake released, power setpoint back to free-roll, then speed and load down."""
        self.stopping = True
        self._enter(Phase.STOPPING)
        plc = self.io.plc
        acts = (self._release_brake, lambda: plc.write_commands(drive_on=False),
                lambda: plc.write_commands(load_on=False))
        for act, (what, done, timeout) in zip(acts, self.safe_stop, strict=True):
            end = self.t + timeout
            if not self._act(act, what, end):
                return
            # DB12's scan counter unchanged as long as the monitor allows: the PLC program is not running
            scans = deque(maxlen=int(math.ceil(self.protocol.plc_frozen_s)) + 1)
            while self.t < end:
                self._second()
                m = self.plc_measurement
                if m is not None and done(m):
                    self.folder.event(self.t, "info", f"safe stop: {what}")
                    break
                scans.append(None if m is None else m["scan_count"])
                if len(scans) == scans.maxlen and None not in scans and len(set(scans)) == 1:
                    self.folder.event(self.t, "fault", "safe stop: the PLC is not scanning (DB12 unchanged), so its "
                                                       "outputs stay at their STOP values (regulator vented, valves "
                                                       "closed, drive coasting); check the rig by hand")
                    return
            else:
                self.folder.event(self.t, "fault", f"safe stop: {what} not confirmed within {timeout:g} s")

    def _act(self, act: Callable[[], None], what: str, end: float) -> bool:
        """Write a safe-stop command, again each second while the PLC refuses it (a link that drops
        once and comes back), until ``end``; whether it was written."""
        failed = None
        while True:
            try:
                act()
                return True
            except PlcError as exc:
                if failed is None:
                    self.folder.event(self.t, "fault", f"safe stop: {what}: the PLC did not take the command ({exc}); "
                                                       "trying again each second")
                failed = exc
            if self.t >= end:
                self.folder.event(self.t, "fault", f"safe stop could not reach the PLC ({failed}); its heartbeat "
                                                   "watchdog releases the brake and drops the load")
                return False
            self._second()

    def free_roll_losses_w(self) -> float | None:
        """Free-roll power now: the end-of-free-roll mean, moved along the losses' measured
        dependence on tyre temperature (fitted over the free roll, where all driving power is loss).
        spec §2: the losses fall as the rig warms, so the braking power rises at constant driving power.
        """
        if self.free_roll_power_w is None:
            return None
        tyre = self.thermal().get("tyre_avg_c")
        if tyre is None or self._loss_reference_c is None:
            return self.free_roll_power_w
        return free_roll_losses_w(self.free_roll_power_w, self._loss_slope_w_per_c, self._loss_reference_c, tyre)

    def _release_brake(self) -> None:
        self.io.plc.write_commands(brake_loop_on=False)
        if self.free_roll_power_w is not None:
            self.io.plc.write_setpoints(driving_power_w=self.free_roll_power_w)

    # -- status ---------------------------------------------------------------------------------
    def status(self) -> dict[str, Any]:
        tcs = self.thermocouples.readings
        m = self.plc_measurement or {}
        thermal = self.thermal()
        return {
            "run_id": self.folder.record.id, "phase": self.phase.value, "t_s": round(self.t, 1),
            "phase_t_s": round(self.t - self.phase_started, 1),
            "shoe_c": tcs["shoe"].temperature_c if "shoe" in tcs else None,
            "beam_c": tcs["beam"].temperature_c if "beam" in tcs else None,
            "tyre_avg_c": thermal.get("tyre_avg_c"), "tyre_max_c": thermal.get("tyre_max_c"),
            "rim_c": thermal.get("rim_c"), "speed_kmh": m.get("speed_kmh"),
            "axle_force_n": m.get("axle_force_n"), "driving_power_w": m.get("driving_power_w"),
            "braking_power_w": m.get("braking_power_w"), "plc_link": self.io.plc.link.connected,
            "prediction": self.prediction,
            "disk_low": self.disk_watch.low if self.disk_watch is not None else None,
        }

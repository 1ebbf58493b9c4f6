"""The alpine-braking test (SPEC 2) from checks to safe stop, on the one clock.

The sequence reads top to bottom in `_sequence`: checks → loading → spin-up → free-roll →
braking. Every sample passes through the limit and fault checks; a tripped check raises
`Abort`, and `run` then stops the rig safely (brake released, power setpoint back to free-roll,
speed down, load down) and records the reason. Samplers: thermocouples every tick (10 Hz);
PLC, heartbeat, load cell and camera folder every tenth tick (1 Hz).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from drivers.camera.regions import TyreGeometry, tyre_statistics
from drivers.s7 import PlcError, PlcUnavailable
from drivers.thermocouples import THERMOCOUPLES, ChannelHealth
from rig_daq import __version__
from rig_daq.acquisition import RigIO
from rig_daq.live import Broadcaster
from rig_daq.runfolder import RunFolder

from .phases import NEXT, Phase
from .request import TestRequest, validate

TICK_S = 0.1
TICKS_PER_SECOND = 10
THERMOCOUPLE_FAULT_S = 1.0   # a channel must be bad this long to stop the test (not one glitch)
LOSS_FIT_SKIP_S = 300.0      # spin-up transients out of the free-roll loss fit
LOSS_FIT_MIN_SPAN_C = 2.0    # below this tyre-temperature spread the losses are taken as constant


class LossFit:
    """Least-squares line of free-roll driving power against tyre temperature, in O(1) memory."""

    def __init__(self) -> None:
        self.n, self._sx, self._sy, self._sxx, self._sxy = 0, 0.0, 0.0, 0.0, 0.0
        self._low, self._high = math.inf, -math.inf

    def add(self, x: float, y: float) -> None:
        self.n += 1
        self._sx += x
        self._sy += y
        self._sxx += x * x
        self._sxy += x * y
        self._low, self._high = min(self._low, x), max(self._high, x)

    def slope(self) -> float:
        """W per °C; 0 when the tyre did not warm enough during free roll to tell."""
        if self.n < 10 or self._high - self._low < LOSS_FIT_MIN_SPAN_C:
            return 0.0
        denominator = self.n * self._sxx - self._sx ** 2
        return (self.n * self._sxy - self._sx * self._sy) / denominator if denominator > 0 else 0.0


class Abort(Exception):
    def __init__(self, reason: str, kind: str = "fault") -> None:
        super().__init__(reason)
        self.reason, self.kind = reason, kind


class AlpineTest:
    """One test run. `run()` returns the final run.json content."""

    def __init__(self, io: RigIO, request: TestRequest, data_dir: str | Path, *,
                 broadcaster: Broadcaster | None = None, progress: Callable[[dict], None] | None = None,
                 run_id: str | None = None, meta: dict[str, Any] | None = None) -> None:
        self.io, self.clock, self.config = io, io.clock, io.config
        self.protocol = io.config.protocol
        self.request, self.limits = validate(request, self.protocol)   # RequestError: nothing created
        self.broadcaster = broadcaster or Broadcaster()
        self.progress = progress
        self.geometry = TyreGeometry.from_config(io.config.camera)
        run_id = run_id or f"{datetime.now(UTC):%Y%m%dT%H%M%SZ}-{request.wheel}-{request.braking_power_w:g}W"
        r = self.request
        self.folder = RunFolder.create(data_dir, run_id, {
            "operator": r.operator, "notes": r.notes, "wheel": r.wheel,
            "setpoints": {"speed_kmh": self.protocol.speed_kmh, "axle_force_n": self.protocol.axle_force_n,
                          "braking_power_w": r.braking_power_w, "free_roll_power_w": None,
                          "driving_power_setpoint_w": None},
            "durations_h": {"free_roll": r.free_roll_h, "braking": r.braking_h},
            "limits": {"brake_c": self.limits.brake_c, "tyre_c": self.limits.tyre_c,
                       "raised": self.limits.raised, "override": self.limits.override},
            "software_version": __version__, "phase": Phase.IDLE.value, "ambient_c": None,
            **(meta or {}),
        })
        self.phase = Phase.IDLE
        self.phase_started = 0.0
        self.t0 = self.clock.now()
        self.t = 0.0
        self._tick_count = 0
        self.stopping = False
        self.latest: dict[str, Any] = {}
        self.free_roll_power_w: float | None = None
        self._free_roll_window: deque[tuple[float, float]] = deque()
        self._loss_fit = LossFit()
        self._loss_slope_w_per_c = 0.0
        self._loss_reference_c: float | None = None
        self._health = {name: ChannelHealth() for name in THERMOCOUPLES}
        self._bad_since: dict[str, float] = {}
        self._plc_lost_at: float | None = None
        self._loadcell_down = False
        self._load_off_since: float | None = None
        self._saturated_since: float | None = None
        self.plc_measurement: dict[str, Any] | None = None
        self._requested_abort: str | None = None

    # -- the sequence -------------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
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
        try:
            self._safe_stop()
        except Exception as exc:
            self.folder.event(self.t, "fault", f"safe stop interrupted ({type(exc).__name__}: {exc}); the PLC's "
                                               "heartbeat watchdog releases the brake and drops the load")
        self._enter(Phase.DONE if outcome == "completed" else Phase.ABORTED)
        meta = self.folder.finish(outcome, reason, at)
        self.broadcaster.publish("end", meta)
        return meta

    def abort(self, reason: str = "operator") -> None:
        """Ask a running test to stop safely (from another thread); acted on within a second."""
        self._requested_abort = reason

    def _sequence(self) -> None:
        p, plc = self.protocol, self.io.plc
        self._enter(Phase.CHECKS)
        self._checks()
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
        if not self._free_roll_window:
            raise Abort("no driving-power sample during free roll")
        self.free_roll_power_w = sum(v for _, v in self._free_roll_window) / len(self._free_roll_window)
        self._loss_slope_w_per_c = self._loss_fit.slope()
        self._loss_reference_c = self.latest.get("thermal", {}).get("tyre_avg_c")
        setpoint = self.free_roll_power_w + self.request.braking_power_w
        self.folder.save(setpoints={**self.folder.meta["setpoints"], "driving_power_setpoint_w": round(setpoint, 2),
                                    "free_roll_power_w": round(self.free_roll_power_w, 2)},
                         free_roll_losses={"w_per_tyre_c": round(self._loss_slope_w_per_c, 3),
                                           "reference_tyre_c": self._loss_reference_c,
                                           "samples": self._loss_fit.n})
        window_min = min(p.free_roll_average_min * 60, self.request.free_roll_h * 3600) / 60
        self.folder.event(self.t, "info", f"free-roll power {self.free_roll_power_w:.1f} W (mean of the last "
                                          f"{window_min:g} min); driving-power setpoint {setpoint:.1f} W")
        self._enter(Phase.BRAKING)
        plc.write_setpoints(driving_power_w=setpoint)
        plc.write_commands(brake_loop_on=True)
        self._run_for(self.request.braking_h * 3600)

    def _checks(self) -> None:
        plc, p = self.io.plc, self.protocol
        m = plc.read_measurements()
        if m["safe_state"] or m["alarm_watchdog"] or m["alarm_overload"]:
            plc.beat()
            plc.write_commands(reset=True, drive_on=False, load_on=False, brake_loop_on=False)
            self._ticks(TICKS_PER_SECOND)
            plc.write_commands(reset=False)
            self._ticks(TICKS_PER_SECOND)
            m = plc.read_measurements()
            if m["safe_state"] or m["alarm_watchdog"] or m["alarm_overload"]:
                raise Abort("check failed: the PLC stays in its safe state after a reset")
            self.folder.event(self.t, "info", "PLC alarms acknowledged before the test")
        if m["drive_running"] or m["brake_loop_active"] or m["speed_kmh"] > 0.5:
            raise Abort("check failed: the rig is already moving (drive or brake loop on)")
        self._ticks(2 * TICKS_PER_SECOND)             # thermocouples: two seconds of samples
        readings = self.latest.get("thermocouples", {})
        bad = [f"{n} {s.status.value}" for n, s in readings.items() if not s.ok]
        if bad or len(readings) < len(THERMOCOUPLES):
            raise Abort(f"check failed: thermocouples not plausible ({', '.join(bad) or 'no readings'})")
        ambient = next((s.cold_junction_c for s in readings.values() if math.isfinite(s.cold_junction_c)), None)
        sample = self.io.loadcell.read()
        if not sample.ok:
            raise Abort(f"check failed: {sample.error}")
        wait = p.camera_silent_intervals * self.config.camera.interval_s + 5
        if not self._wait(lambda: "thermal" in self.latest, wait):
            raise Abort(f"check failed: no camera export within {wait:g} s in {self.io.camera.directory}")
        self.folder.save(ambient_c=ambient)
        self.folder.event(self.t, "info", f"checks passed: PLC, thermocouples, load cell {sample.force_n:.0f} N, "
                                          f"camera, ambient {ambient} °C")

    # -- time passing -------------------------------------------------------------------------
    def _ticks(self, n: int) -> None:
        for _ in range(n):
            self._tick()

    def _wait(self, done: Callable[[], bool], timeout_s: float) -> bool:
        end = self.t + timeout_s
        while self.t < end:
            self._tick()
            if done():
                return True
        return False

    def _hold_until(self, ok: Callable[[dict], bool], what: str) -> None:
        """Tick until ``ok`` has held on the PLC's measurements for settle_s, or abort."""
        p = self.protocol
        held_since, end = None, self.t + p.reach_timeout_s
        while self.t < end:
            self._ticks(TICKS_PER_SECOND)
            m = self.plc_measurement
            if m is not None and ok(m):
                held_since = self.t if held_since is None else held_since
                if self.t - held_since >= p.settle_s:
                    return
            else:
                held_since = None
        raise Abort(f"{what} not reached within {p.reach_timeout_s:g} s")

    def _run_for(self, seconds: float) -> None:
        end = self.phase_started + seconds
        while self.t < end - 1e-9:
            self._tick()

    def _enter(self, phase: Phase) -> None:
        if phase not in NEXT[self.phase] and phase is not self.phase:
            raise RuntimeError(f"no transition {self.phase.value} → {phase.value}")
        self.phase, self.phase_started = phase, self.t
        self.folder.event(self.t, "phase", phase.value)
        self.folder.save(phase=phase.value)
        self.broadcaster.publish("phase", {"t_s": self.t, "phase": phase.value})

    def _tick(self) -> None:
        self.clock.sleep(TICK_S)
        self._tick_count += 1
        self.t = self.clock.now() - self.t0
        self._sample_thermocouples()
        if self._tick_count % TICKS_PER_SECOND == 0:
            self._sample_plc()
            self._sample_loadcell()
            self._poll_camera()
            self.folder.flush()
            if self._requested_abort and not self.stopping:
                raise Abort(self._requested_abort, "operator")
            if self.progress is not None:
                self.progress(self.status())

    # -- samplers and checks ------------------------------------------------------------------
    def _sample_thermocouples(self) -> None:
        t, health = self.t, self._health
        readings = {n: health[n].check(s) for n, s in self.io.thermocouples.read().items() if n in health}
        self.latest["thermocouples"] = readings
        samples = [readings.get(n) for n in THERMOCOUPLES]
        row: list[Any] = [None if s is None else s.temperature_c for s in samples]
        row += ["missing" if s is None else s.status.value for s in samples]
        row.append(next((s.cold_junction_c for s in readings.values()), math.nan))
        self.folder.row("thermocouples.csv", t, row)
        if self.broadcaster.listening:
            self.broadcaster.publish("thermocouples",
                                     {"t_s": t, **{f"{n}_c": s.temperature_c for n, s in readings.items()}})
        if self.stopping:
            return
        shoe = readings.get("shoe")
        if shoe is not None and shoe.ok and shoe.temperature_c > self.limits.brake_c:
            raise Abort(f"brake temperature {shoe.temperature_c:.1f} °C above the {self.limits.brake_c:g} °C limit",
                        "limit")
        if all(s is not None and s.ok for s in samples):
            if self._bad_since:
                self._bad_since.clear()
            return
        for name, s in zip(THERMOCOUPLES, samples, strict=True):
            if s is not None and s.ok:
                self._bad_since.pop(name, None)
                continue
            since = self._bad_since.setdefault(name, t)
            if t - since >= THERMOCOUPLE_FAULT_S - 1e-9:
                what = "missing" if s is None else s.status.value.replace("_", " ")
                detail = f" ({s.detail})" if s is not None and s.detail else ""
                raise Abort(f"thermocouple {name}: {what}{detail}")

    def _sample_plc(self) -> None:
        t, plc, p = self.t, self.io.plc, self.protocol
        try:
            plc.beat()
            m = plc.read_measurements()
        except PlcUnavailable as exc:
            if self._plc_lost_at is None:
                self._plc_lost_at = t
                self.folder.event(t, "gap", f"PLC link lost: {exc}")
            self.plc_measurement = None
            if not self.stopping and t - self._plc_lost_at >= p.plc_lost_abort_s:
                raise Abort(f"PLC unreachable for {t - self._plc_lost_at:.0f} s ({exc}); its watchdog releases "
                            "the brake and the load") from None
            return
        if self._plc_lost_at is not None:
            self.folder.event(t, "gap", f"PLC link regained after {t - self._plc_lost_at:.1f} s")
            self._plc_lost_at = None
        self.plc_measurement = m
        free_roll = self.free_roll_losses_w() if self.phase is Phase.BRAKING else None
        braking = None if free_roll is None else m["driving_power_w"] - free_roll
        m["braking_power_w"], m["free_roll_power_w"] = braking, free_roll
        self.folder.row("plc.csv", t, [self.phase.value, m["speed_kmh"], m["driving_power_w"], braking, free_roll,
                                       m["motor_torque_nm"], m["braking_pressure_bar"], m["axle_force_n"],
                                       m["ppr_command_bar"], m["pcv_command_pct"], m["dcv_state"],
                                       m["drive_running"], m["load_active"], m["brake_loop_active"], m["safe_state"],
                                       m["alarm_watchdog"], m["alarm_ppr_saturated"], m["alarm_overload"],
                                       m["alarm_drive_fault"]])
        self.broadcaster.publish("plc", {"t_s": t, "phase": self.phase.value, **m})
        if self.phase is Phase.FREE_ROLL:
            tyre = self.latest.get("thermal", {}).get("tyre_avg_c")
            if tyre is not None and t - self.phase_started >= LOSS_FIT_SKIP_S:
                self._loss_fit.add(tyre, m["driving_power_w"])
            window = self._free_roll_window
            window.append((t, m["driving_power_w"]))
            while window and window[0][0] < t - p.free_roll_average_min * 60:
                window.popleft()
        if self.stopping:
            return
        if m["safe_state"] or m["alarm_watchdog"] or m["alarm_overload"]:
            alarms = [k for k in ("alarm_watchdog", "alarm_overload") if m[k]]
            raise Abort(f"the PLC went to its safe state ({', '.join(alarms) or 'safe_state'})")
        if self.phase in (Phase.FREE_ROLL, Phase.BRAKING):
            off = abs(m["axle_force_n"] - p.axle_force_n) > p.load_fault_pct / 100 * p.axle_force_n
            self._load_off_since = (self._load_off_since or t) if off else None
            if off and t - self._load_off_since >= p.load_fault_s:
                raise Abort(f"axle load {m['axle_force_n']:.0f} N out of {p.axle_force_n:g} N ± "
                            f"{p.load_fault_pct:g} % for {p.load_fault_s:g} s")
        if self.phase is Phase.BRAKING:
            sat = m["alarm_ppr_saturated"]
            self._saturated_since = (self._saturated_since or t) if sat else None
            if sat and t - self._saturated_since >= p.ppr_saturated_abort_s:
                raise Abort(f"braking pressure at the regulator's limit for {p.ppr_saturated_abort_s:g} s: "
                            "the braking power cannot be held")

    def _sample_loadcell(self) -> None:
        sample = self.io.loadcell.read()
        self.folder.row("loadcell.csv", self.t, [sample.force_n, sample.ok])
        if not sample.ok and not self._loadcell_down:
            self.folder.event(self.t, "gap", sample.error or "load cell offline")
        elif sample.ok and self._loadcell_down:
            self.folder.event(self.t, "gap", "load cell back")
        self._loadcell_down = not sample.ok

    def _poll_camera(self) -> None:
        t = self.t
        for export in self.io.camera.poll():
            if not export.ok:
                self.folder.event(t, "fault", f"camera export unreadable: {export.error}")
                continue
            try:
                stats = tyre_statistics(export.thermogram.celsius, self.geometry, str(export.path))
            except ValueError as exc:
                self.folder.event(t, "fault", f"camera geometry: {exc}")
                continue
            name = self.folder.ingest_image(export.path)
            self.latest["thermal"] = stats
            self.folder.row("thermal.csv", t, [name, stats["tyre_avg_c"], stats["tyre_max_c"], stats["rim_c"]])
            self.broadcaster.publish("thermal", {"t_s": t, **stats})
            if not self.stopping and stats["tyre_avg_c"] > self.limits.tyre_c:
                raise Abort(f"average tyre temperature {stats['tyre_avg_c']:.1f} °C above the "
                            f"{self.limits.tyre_c:g} °C limit", "limit")
        if self.phase is Phase.BRAKING and not self.stopping and \
                self.io.camera.stalled(self.protocol.camera_silent_intervals):
            raise Abort(f"camera silent for {self.io.camera.silent_for_s():.0f} s (more than "
                        f"{self.protocol.camera_silent_intervals:g} intervals) while braking")

    # -- safe stop ------------------------------------------------------------------------------
    def _safe_stop(self) -> None:
        """Brake released, power setpoint back to free-roll, then speed and load down."""
        self.stopping = True
        self._enter(Phase.STOPPING)
        plc = self.io.plc
        steps: list[tuple[Callable[[], None], Callable[[dict], bool], float, str]] = [
            (lambda: self._release_brake(), lambda m: m["braking_pressure_bar"] < 0.1, 15.0, "brake released"),
            (lambda: plc.write_commands(drive_on=False), lambda m: m["speed_kmh"] < 0.5, 120.0, "wheel stopped"),
            (lambda: plc.write_commands(load_on=False), lambda m: m["axle_force_n"] < 500.0, 120.0, "axle unloaded"),
        ]
        for act, done, timeout, what in steps:
            try:
                act()
            except PlcError as exc:
                self.folder.event(self.t, "fault", f"safe stop could not reach the PLC ({exc}); its heartbeat "
                                                   "watchdog releases the brake and drops the load")
                return
            end = self.t + timeout
            while self.t < end:
                self._ticks(TICKS_PER_SECOND)
                if self.plc_measurement is not None and done(self.plc_measurement):
                    self.folder.event(self.t, "info", f"safe stop: {what}")
                    break
            else:
                self.folder.event(self.t, "fault", f"safe stop: {what} not confirmed within {timeout:g} s")

    def free_roll_losses_w(self) -> float | None:
        """Free-roll power now: the end-of-free-roll mean, moved along the losses' measured
        dependence on tyre temperature (fitted over the free roll, where all driving power is loss).
        SPEC 2: the losses fall as the rig warms, so the braking power rises at constant driving power.
        """
        if self.free_roll_power_w is None:
            return None
        tyre = self.latest.get("thermal", {}).get("tyre_avg_c")
        if tyre is None or self._loss_reference_c is None:
            return self.free_roll_power_w
        return self.free_roll_power_w + self._loss_slope_w_per_c * (tyre - self._loss_reference_c)

    def _release_brake(self) -> None:
        self.io.plc.write_commands(brake_loop_on=False)
        if self.free_roll_power_w is not None:
            self.io.plc.write_setpoints(driving_power_w=self.free_roll_power_w)

    # -- status ---------------------------------------------------------------------------------
    def status(self) -> dict[str, Any]:
        tcs = self.latest.get("thermocouples", {})
        m = self.plc_measurement or {}
        thermal = self.latest.get("thermal", {})
        return {
            "run_id": self.folder.meta["id"], "phase": self.phase.value, "t_s": round(self.t, 1),
            "phase_t_s": round(self.t - self.phase_started, 1),
            "shoe_c": tcs["shoe"].temperature_c if "shoe" in tcs else None,
            "beam_c": tcs["beam"].temperature_c if "beam" in tcs else None,
            "tyre_avg_c": thermal.get("tyre_avg_c"), "tyre_max_c": thermal.get("tyre_max_c"),
            "rim_c": thermal.get("rim_c"), "speed_kmh": m.get("speed_kmh"),
            "axle_force_n": m.get("axle_force_n"), "driving_power_w": m.get("driving_power_w"),
            "braking_power_w": m.get("braking_power_w"), "plc_link": self._plc_lost_at is None,
        }

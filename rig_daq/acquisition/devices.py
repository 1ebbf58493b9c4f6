"""The rig's devices with one face, in the manner of ophyd's: `describe()` (the columns of the
run-folder file a device fills, from `rig_daq.schema`) and `read(t)` (its records now).

A `Record` is what one reading gives the acquisition loop: the row for its CSV (by the schema's
column names), the readings its safety-table group checks, events in words and, for the camera,
the export to keep. The loop (`loop.py`) does the rest, the same for every device.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple, Protocol

from drivers.camera.regions import TyreGeometry, tyre_statistics
from drivers.camera.watcher import ExportWatcher
from drivers.link import Link
from drivers.loadcell import LoadCell
from drivers.s7 import PlcClient, PlcUnavailable
from drivers.s7.dbmap import MEASUREMENTS
from drivers.thermocouples import THERMOCOUPLES, ChannelHealth, TcSample, TcStatus, ThermocoupleSource
from rig_daq.runfolder import MB, RunFolder, free_bytes
from rig_daq.schema import FILES, Column

POLL_HZ = 1.0   # the data disk is looked at once a second
CAMERA_POLL_HZ = 5.0   # the camera folder: a stat of the folder unless it changed (bench/reaction.py)

Event = tuple[str, str]


class Record(NamedTuple):
    row: dict[str, Any] | None            # the CSV row (None: nothing to write)
    checks: Mapping[str, Any] | None      # readings for the safety table's group (None: nothing to check)
    events: tuple[Event, ...] = ()        # (kind, message) for events.csv
    image: Path | None = None             # a camera export to keep; the row's "file" gets its name


class Device(Protocol):
    file: str | None                      # the run-folder CSV it fills (rig_daq.schema.FILES), None: none
    group: str                            # its group in the safety table
    provides: tuple[str, ...]             # the readings its records' checks may hold (the table's wiring)
    live: str | None                      # the kind of item subscribers get (None: not published)
    live_keys: tuple[str, ...] | None     # the row's keys in that item (None: every value read)
    rate_hz: float

    def describe(self) -> dict[str, Column]: ...

    def read(self, t: float) -> tuple[Record, ...]: ...


class _Described:
    file: str | None = None

    def describe(self) -> dict[str, Column]:
        return {c.name: c for c in FILES[self.file].columns} if self.file else {}


class Gaps:
    """One event when a link is lost and one when it is back (the driver keeps the record)."""

    def __init__(self, what: str) -> None:
        self.what, self.lost, self.back = what, 0, 0

    def events(self, link: Link, detail: str | None = None) -> tuple[Event, ...]:
        out: list[Event] = []
        outages = link.outages
        if len(outages) > self.lost:
            self.lost = len(outages)
            out.append(("gap", f"{self.what} lost" + (f": {detail}" if detail else "")))
        if outages and outages[-1].regained_at is not None and self.back < len(outages):
            o = outages[-1]
            out.append(("gap", f"{self.what} back after {o.regained_at - o.lost_at:.1f} s"))
            self.back = len(outages)
        return tuple(out)


def since_start(link: Link, t0: float) -> float | None:
    """When the device last answered, as test time (None: never)."""
    return None if link.answered_at is None else link.answered_at - t0


class ThermocoupleDevice(_Described):
    """The J-type chain, with rig-daq's health checks (stale, frozen, jump) on each channel."""

    file, group, live = "thermocouples.csv", "thermocouples", "thermocouples"
    live_keys = tuple(f"{n}_c" for n in THERMOCOUPLES)
    provides = (*THERMOCOUPLES, "shoe_c")   # each channel's fault in words (None: fine), the shoe when sound
    rate_hz = FILES["thermocouples.csv"].rows_per_s
    _KEYS = tuple((name, f"{name}_c", f"{name}_status") for name in THERMOCOUPLES)

    def __init__(self, source: ThermocoupleSource) -> None:
        self.source = source
        self.health = {name: ChannelHealth() for name in THERMOCOUPLES}
        self.readings: dict[str, TcSample] = {}
        self._row: dict[str, Any] = {}       # the same keys every tick: reused (the 10 Hz path)
        self._checks: dict[str, Any] = {}
        self._records = (Record(self._row, self._checks),)

    def read(self, t: float) -> tuple[Record, ...]:
        health, source = self.health, self.source.read()
        row, checks = self._row, self._checks
        self.readings = readings = {}
        cold_junction = shoe = None
        for name, temperature, status in self._KEYS:
            s = source.get(name)
            if s is None:
                row[temperature], row[status], checks[name] = None, "missing", "missing"
                continue
            readings[name] = s = health[name].check(s)
            cold_junction = s.cold_junction_c
            row[temperature] = s.temperature_c
            if s.status is TcStatus.OK:
                row[status], checks[name] = "ok", None
                if name == "shoe":
                    shoe = s.temperature_c
            else:
                row[status] = s.status.value
                checks[name] = s.status.value.replace("_", " ") + (f" ({s.detail})" if s.detail else "")
        row["cold_junction_c"] = cold_junction
        checks["shoe_c"] = shoe
        return self._records   # the same row and checks, refilled


class Plc(_Described):
    """DB12 through the S7 client, the heartbeat with each read. The row's computed columns (phase,
    braking power) are added by the test (the loop's ``derive``)."""

    file, group, live, live_keys = "plc.csv", "plc", "plc", None
    rate_hz = FILES["plc.csv"].rows_per_s
    provides = (*MEASUREMENTS.names, "answered_t")

    def __init__(self, plc: PlcClient, t0: float) -> None:
        self.plc, self.t0 = plc, t0
        self.measurement: dict[str, Any] | None = None
        self.gaps = Gaps("PLC link")

    def read(self, t: float) -> tuple[Record, ...]:
        plc = self.plc
        try:
            plc.beat()
            m = plc.read_measurements()
        except PlcUnavailable as exc:
            self.measurement = None
            return (Record(None, {"answered_t": since_start(plc.link, self.t0)}, self.gaps.events(plc.link, str(exc))),)
        self.measurement = m
        m["answered_t"] = since_start(plc.link, self.t0)   # for the PLC monitor; the CSV keeps its columns only
        return (Record(m, m, self.gaps.events(plc.link)),)


class LoadCellDevice(_Described):
    """The WP231 over Modbus."""

    file, group, live, live_keys = "loadcell.csv", "loadcell", None, None
    rate_hz = FILES["loadcell.csv"].rows_per_s
    provides = ("answered_t",)

    def __init__(self, cell: LoadCell, t0: float) -> None:
        self.cell, self.t0 = cell, t0
        self.gaps = Gaps("load cell")

    def read(self, t: float) -> tuple[Record, ...]:
        sample = self.cell.read()
        link = self.cell.link
        return (Record({"axle_force_n": sample.force_n, "ok": sample.ok}, {"answered_t": since_start(link, self.t0)},
                       self.gaps.events(link, sample.error)),)


class Camera(_Described):
    """The FLIR export folder: L1 / A1 / A2 of each new export, and how long the camera has been silent."""

    file, group, live = "thermal.csv", "camera", "thermal"
    live_keys = ("tyre_avg_c", "tyre_max_c", "rim_c")
    rate_hz = CAMERA_POLL_HZ
    provides = (*live_keys, "readable_t")

    def __init__(self, watcher: ExportWatcher, geometry: TyreGeometry, t0: float) -> None:
        self.watcher, self.geometry, self.t0 = watcher, geometry, t0
        self.latest: dict[str, Any] | None = None   # the last row: file and statistics
        watcher.begin(time.time())   # the camera's folder holds the last test's exports: not this one's
        self._told = 0
        self._silence: dict[str, float] = {}           # a poll with nothing new: the same record, refilled
        self._quiet = (Record(None, self._silence),)

    def _left_alone(self) -> tuple[tuple[str, str], ...]:
        """One event naming the exports from before the test (more, if more turn up later)."""
        old = self.watcher.before_start
        if len(old) == self._told:
            return ()
        new, self._told = old[self._told:], len(old)
        names = ", ".join(p.name for p in new) if len(new) <= 3 else f"{new[0].name} … {new[-1].name}"
        return (("info", f"camera: {len(new)} export{'s' if len(new) > 1 else ''} in {self.watcher.directory} "
                         f"taken before this test ({names}) left there, not taken in"),)

    def read(self, t: float) -> tuple[Record, ...]:
        exports = self.watcher.poll()
        w = self.watcher
        readable_t = (w.last_readable_at if w.last_readable_at is not None else w.started_at) - self.t0
        if not exports and len(w.before_start) == self._told:   # the common case: nothing new
            self._silence["readable_t"] = readable_t
            return self._quiet
        records = []
        if told := self._left_alone():
            records.append(Record(None, None, told))
        for export in exports:
            if not export.ok:
                records.append(Record(None, None, (("fault", f"camera export skipped: {export.error}"),)))
                continue
            try:
                stats = tyre_statistics(export.thermogram.celsius, self.geometry, str(export.path))
            except ValueError as exc:
                records.append(Record(None, None, (("fault", f"camera geometry: {exc}"),)))
                continue
            self.latest = row = {"file": "", **stats}
            records.append(Record(row, stats, image=export.path))
        records.append(Record(None, {"readable_t": readable_t}))
        return tuple(records)


class DataDisk(_Described):
    """The run folder's disk: a failed write, and the free space."""

    group, live, live_keys, rate_hz = "disk", None, None, POLL_HZ
    provides = ("write_error", "free_mb")

    def __init__(self, folder: RunFolder) -> None:
        self.folder = folder

    def read(self, t: float) -> tuple[Record, ...]:
        return (Record(None, {"write_error": self.folder.write_error, "free_mb": free_bytes(self.folder.path) / MB}),)


def provided() -> dict[str, tuple[str, ...]]:
    """Each safety-table group's readings, as the devices provide them (what `Safety` checks its wiring on)."""
    return {d.group: d.provides for d in (ThermocoupleDevice, Plc, LoadCellDevice, Camera, DataDisk)}

"""The acquisition loop: sample → record → publish → check, written once for every device.

Each tick of the one clock (the fastest stream's period: the thermocouples' 10 Hz, from the
schema) reads the devices that are due; each record's events go to events.csv, its row (after the
test's ``derive`` hooks have added computed columns) to its CSV and to live subscribers, then the
test's ``observe`` hooks see it, then the safety table checks it. Once a second the files are
flushed, the data disk is checked and the ``every_second`` hooks run (drills, abort requests,
progress). A trip raises `Abort` from the check, out of `tick`. The hooks are taken as they stand
at the first tick. Ticks keep their deadlines (the first tick's time + n periods): on a real clock
a tick's own work does not stretch the period; a tick a whole period late comes at once, and
the deadlines start again from it (no burst of ticks to catch up).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from drivers.clock import Clock
from rig_daq.live import Broadcaster
from rig_daq.runfolder import RunFolder

from .devices import DataDisk, Device

Hook = Callable[[float, dict[str, Any]], None]


class Acquisition:
    def __init__(self, clock: Clock, folder: RunFolder, safety: Any, broadcaster: Broadcaster,
                 devices: Sequence[Device], t0: float | None = None) -> None:
        """``safety``: anything with ``check(group, t, readings)`` (rig_daq.protocol.safety.Safety);
        ``t0``: the clock time test time counts from (now if None)."""
        self.clock, self.folder, self.safety, self.broadcaster = clock, folder, safety, broadcaster
        self.devices = tuple(devices)
        self.ticks_per_s = round(max(d.rate_hz for d in self.devices))
        self.tick_s = 1.0 / self.ticks_per_s
        self._every = {d: max(1, round(self.ticks_per_s / d.rate_hz)) for d in self.devices}
        self.disk = DataDisk(folder)
        self.derive: dict[str, list[Hook]] = {}       # by file: add computed columns before the row is written
        self.observe: dict[str, list[Hook]] = {}      # by file: see the row once it is written and published
        self.every_second: list[Callable[[], None]] = []
        self.t0 = clock.now() if t0 is None else t0
        self.t = 0.0
        self.ticks_done = 0
        self._schedule: list[tuple[int, Callable[[], None]]] | None = None
        self._disk: Callable[[], None] = lambda: None
        self._due: float | None = None   # the clock time the last tick was due

    def device(self, file: str) -> Any:
        return next(d for d in self.devices if d.file == file)

    def tick(self) -> None:
        if self._schedule is None:
            self._schedule = self._plan()
        clock, period = self.clock, self.tick_s
        now = clock.now()
        due = now if self._due is None else self._due   # when the last tick was due
        late = now - due                                # 0 on a simulated clock: work takes no time
        if late >= period:    # a whole period late: this tick at once, and no burst to catch up
            self._due = now
        else:
            clock.sleep(period - late if late > 1e-6 else period)
            self._due = due + period
        self.ticks_done = n = self.ticks_done + 1
        self.t = self.clock.now() - self.t0
        for every, sample in self._schedule:
            if n % every == 0:
                sample()
        if n % self.ticks_per_s == 0:
            self.folder.flush()
            self._disk()
            for hook in self.every_second:
                hook()

    def ticks(self, n: int) -> None:
        for _ in range(n):
            self.tick()

    def wait(self, done: Callable[[], bool], timeout_s: float) -> bool:
        """Tick until ``done()`` or ``timeout_s`` of test time has passed; whether it was done."""
        end = self.t + timeout_s
        while self.t < end:
            self.tick()
            if done():
                return True
        return False

    def _plan(self) -> list[tuple[int, Callable[[], None]]]:
        """Each device's sampler, built once at the first tick with the hooks registered by then.

        A closure per device rather than one generic method: this runs 10 times a second for 8 h
        (288,000 ticks), and local names are what CPython looks up fastest."""
        self._disk = self._sampler(self.disk)
        return [(self._every[d], self._sampler(d)) for d in self.devices]

    def _sampler(self, device: Device) -> Callable[[], None]:
        folder, safety, broadcaster = self.folder, self.safety, self.broadcaster
        read, file, group, live, keys = device.read, device.file, device.group, device.live, device.live_keys
        derive, observe = tuple(self.derive.get(file, ())), tuple(self.observe.get(file, ()))
        event, write, ingest, check, publish = folder.event, folder.row, folder.ingest_image, safety.check, \
            broadcaster.publish

        def sample() -> None:
            t = self.t
            for row, checks, events, image in read(t):
                for kind, message in events:
                    event(t, kind, message)
                if row is not None:
                    if image is not None:
                        row["file"] = ingest(image)
                    for hook in derive:
                        hook(t, row)
                    write(file, t, row)
                    if live is not None and broadcaster.listening:
                        publish(live, {"t_s": t, **row} if keys is None else {"t_s": t, **{k: row[k] for k in keys}})
                    for hook in observe:
                        hook(t, row)
                if checks is not None:
                    check(group, t, checks)

        return sample

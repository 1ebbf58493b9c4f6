"""The acquisition keeps its 10 Hz deadlines on a clock where work takes time (a real one): a
tick's own work does not stretch the period, and a tick a whole period late comes at once with no
burst of catch-up ticks after it. A monitor's hold is met within its tolerance of the hold."""

from rig_daq.acquisition.devices import Record
from rig_daq.acquisition.loop import Acquisition
from rig_daq.live import Broadcaster
from rig_daq.protocol.monitors import HOLD_TOLERANCE_S, Above
from rig_daq.runfolder import RunFolder
from rig_daq.schema import RunMeta


class WallClock:
    """Time passes only when slept or when a read takes it (``work``)."""

    def __init__(self) -> None:
        self.t, self.slept = 0.0, []

    def now(self) -> float:
        return self.t

    def sleep(self, dt_s: float) -> None:
        self.slept.append(round(dt_s, 6))
        self.t += max(dt_s, 0.0)


class SlowReader:
    """A 10 Hz device whose read takes the next duration of ``work`` (s)."""

    file, group, live, live_keys, rate_hz = None, "none", None, None, 10.0

    def __init__(self, clock: WallClock, work: list[float]) -> None:
        self.clock, self.work = clock, list(work)

    def describe(self) -> dict:
        return {}

    def read(self, t: float) -> tuple[Record, ...]:
        self.clock.t += self.work.pop(0) if self.work else 0.0
        return ()


class NoChecks:
    def check(self, group: str, t: float, readings: object) -> None:
        pass


def _loop(tmp_path, work: list[float]) -> tuple[Acquisition, WallClock]:
    clock = WallClock()
    folder = RunFolder.create(tmp_path, RunMeta(id="r1", wheel="dual-steel"))
    return Acquisition(clock, folder, NoChecks(), Broadcaster(), [SlowReader(clock, work)]), clock


def test_a_ticks_work_does_not_stretch_the_period(tmp_path):
    loop, clock = _loop(tmp_path, [0.03] * 5)
    loop.ticks(5)
    assert clock.slept == [0.1, 0.07, 0.07, 0.07, 0.07]
    assert round(clock.now(), 6) == 0.53   # five deadlines 0.1 s apart, and the last tick's work


def test_a_late_tick_comes_at_once_and_no_burst_follows(tmp_path):
    loop, clock = _loop(tmp_path, [0.0, 0.25, 0.0, 0.0])
    loop.ticks(4)
    # the second read took 0.25 s: the third tick comes at once, the fourth a whole period after it
    assert clock.slept == [0.1, 0.1, 0.1]
    assert round(loop.t, 6) == 0.55


def test_a_hold_is_met_within_its_tolerance():
    monitor = Above("x", 1.0, "°C", hold_s=1.0)
    assert monitor.update(0.0, 2.0) is None
    assert monitor.update(1.0 - 2 * HOLD_TOLERANCE_S, 2.0) is None
    assert monitor.update(1.0 - HOLD_TOLERANCE_S / 2, 2.0) is not None

"""The test's progress on a terminal: a bar over the whole protocol (rich), plain lines otherwise.

The bar counts test seconds, so rich's remaining-time column is the wall-clock ETA at the speed
the test is going (real time on the rig, ×N on the simulator). Off a terminal (a log, a pipe) a
line at each phase change and every 15 minutes of test time.
"""

from __future__ import annotations

import sys
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, Progress, TaskProgressColumn, TextColumn, TimeRemainingColumn

from rig_daq.prediction import estimate_words
from rig_daq.protocol.phases import SET_UP_S

LINE_EVERY_S = 900.0


def _f(value: float | None, digits: int = 1) -> str:
    return "—" if value is None else f"{value:.{digits}f}"


def readings(s: dict[str, Any]) -> str:
    text = (f"shoe {_f(s.get('shoe_c'))} °C  tyre {_f(s.get('tyre_avg_c'))} °C  speed {_f(s.get('speed_kmh'))} "
            f"km/h  load {_f(s.get('axle_force_n'), 0)} N  braking {_f(s.get('braking_power_w'), 0)} W")
    if s.get("prediction"):
        text += f"  model: {estimate_words(s['prediction'])}"
    return text


class TestProgress:
    """Call with a status dict (phase, t_s, readings…); ``close()`` at the end."""

    __test__ = False   # not a pytest test class

    def __init__(self, free_roll_h: float, braking_h: float, quiet: bool = False, stream: Any = None) -> None:
        self.total_s = SET_UP_S + (free_roll_h + braking_h) * 3600
        self.quiet = quiet
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self._phase: str | None = None
        self._line_t = -1e9
        self._bar: Progress | None = None
        self._task = None
        if self.tty and not quiet:
            self._bar = Progress(TextColumn("{task.fields[phase]:>9}"), BarColumn(), TaskProgressColumn(),
                                 TextColumn("{task.fields[times]}"), TextColumn("ETA"), TimeRemainingColumn(),
                                 TextColumn("{task.fields[readings]}"),
                                 console=Console(file=self.stream), refresh_per_second=5)
            self._task = self._bar.add_task("test", total=self.total_s, phase="", times="", readings="")
            self._bar.start()

    def times(self, t_s: float) -> str:
        left = max(self.total_s - t_s, 0.0)
        return f"{t_s / 3600:.2f} h done, {left / 3600:.2f} h left"

    def __call__(self, s: dict[str, Any]) -> None:
        if self.quiet:
            return
        t, phase = s.get("t_s") or 0.0, s.get("phase", "")
        if self._bar is not None:
            self._bar.update(self._task, completed=min(t, self.total_s), phase=phase, times=self.times(t),
                             readings=readings(s))
        elif phase != self._phase or t - self._line_t >= LINE_EVERY_S:
            share = min(t / self.total_s, 1.0) * 100
            print(f"{phase:>9s}  {share:3.0f} %  {self.times(t)}  {readings(s)}", file=self.stream, flush=True)
            self._line_t = t
        self._phase = phase

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None

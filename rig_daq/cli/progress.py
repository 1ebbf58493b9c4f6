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

from rig_daq.protocol.phases import SET_UP_S
from rig_daq.timeaxis import hmmss

from .output import estimate_words, quantity

LINE_EVERY_S = 900.0


HELD_PCT = 5.0   # the braking power counts as held once within this much of its setpoint


def readings(s: dict[str, Any], braking: str | None = None) -> str:
    """One line of readings; ``braking`` stands for the braking power until it is held."""
    power = braking or quantity(s.get("braking_power_w"), 0, "W")
    text = (f"shoe {quantity(s.get('shoe_c'), 1, '°C')}  tyre {quantity(s.get('tyre_avg_c'), 1, '°C')}  "
            f"speed {quantity(s.get('speed_kmh'), 1, 'km/h')}  load {quantity(s.get('axle_force_n'), 0, 'N')}  "
            f"braking {power}")
    if s.get("prediction"):
        text += f"  model: {estimate_words(s['prediction'])}"
    return text


class TestProgress:
    """Call with a status dict (phase, t_s, readings…); ``close()`` at the end."""

    __test__ = False   # not a pytest test class

    def __init__(self, free_roll_h: float, braking_h: float, quiet: bool = False, stream: Any = None,
                 braking_power_w: float | None = None) -> None:
        self.total_s = SET_UP_S + (free_roll_h + braking_h) * 3600
        self.braking_power_w = braking_power_w
        self._held = False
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

    def _braking(self, s: dict[str, Any]) -> str | None:
        """"ramping to 2500 W" from brake-on until the power is first held; the measured value after."""
        setpoint, power = self.braking_power_w, s.get("braking_power_w")
        if s.get("phase") != "braking" or setpoint is None or self._held:
            return None
        if power is not None and abs(power - setpoint) <= HELD_PCT / 100 * setpoint:
            self._held = True
            return None
        return f"ramping to {setpoint:g} W"

    def __call__(self, s: dict[str, Any]) -> None:
        if self.quiet:
            return
        t, phase = s.get("t_s") or 0.0, s.get("phase", "")
        line = readings(s, self._braking(s))
        if self._bar is not None:
            self._bar.update(self._task, completed=min(t, self.total_s), phase=phase, times=self.times(t),
                             readings=line)
        elif phase != self._phase or t - self._line_t >= LINE_EVERY_S:
            share = min(t / self.total_s, 1.0) * 100
            print(f"{phase:>9s}  {share:3.0f} %  {self.times(t)}  {line}", file=self.stream, flush=True)
            self._line_t = t
        self._phase = phase

    def event(self, t_s: float, kind: str, message: str) -> None:
        """An event of the run as one line above the bar (phase changes are the bar's own)."""
        if self.quiet or kind == "phase":
            return
        text = f"{hmmss(t_s)}  {kind}: {message}"
        if self._bar is not None:
            self._bar.console.print(text, markup=False, highlight=False)
        else:
            print(text, file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None

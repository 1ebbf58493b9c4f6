"""PID controller of the PLC's loops: output limits, anti-windup, bumpless enable."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Pid:
    kp: float
    ki: float
    kd: float = 0.0
    out_min: float = 0.0
    out_max: float = 1.0
    integral: float = 0.0
    _previous_error: float | None = None
    saturated: bool = False      # held at the upper limit (the regulator can give no more)

    def reset(self, output: float = 0.0, error: float = 0.0) -> None:
        """Bumpless start: the next output continues from ``output``."""
        self.integral = min(max(output, self.out_min), self.out_max) - self.kp * error
        self._previous_error = None
        self.saturated = False

    def update(self, error: float, dt_s: float) -> float:
        derivative = 0.0 if self._previous_error is None or dt_s <= 0 else (error - self._previous_error) / dt_s
        self._previous_error = error
        proportional = self.kp * error
        candidate = self.integral + self.ki * error * dt_s
        output = proportional + candidate + self.kd * derivative
        high, low = output > self.out_max, output < self.out_min
        # anti-windup: integrate only while the output is inside its limits, or when the error
        # would bring it back inside
        if not ((high and error > 0) or (low and error < 0)):
            self.integral = min(max(candidate, self.out_min), self.out_max)
        self.saturated = high
        return min(max(output, self.out_min), self.out_max)

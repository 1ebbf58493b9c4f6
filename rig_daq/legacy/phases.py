"""The test's phases and braking power, found in the PLC GUI's log (speed, driving power, force).

The rules are the protocol's (drivers.config.ProtocolConfig): a target counts as reached when it
holds within its tolerance for settle_s; brake-on is the driving power's step up; the braking
power is what `rig-daq run` logs (rig_daq.protocol.alpine): driving power minus the free-roll
power of the last minutes before brake-on, moved along the losses' fitted dependence on tyre
temperature.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig_daq.config import ProtocolConfig
from rig_daq.protocol.losses import LOSS_FIT_SKIP_S, LossFit, free_roll_losses_w
from rig_daq.protocol.phases import Phase

from .sources import LegacyFileError, Source

LOAD_STARTED = 0.02     # of the held axle force: the load is going on
STEP_STARTED = 0.10     # of the driving power's step: the brake is on
STEP_ENDED = 0.50       # the brake is off again
PROTOCOL = ProtocolConfig()


@dataclass(frozen=True)
class Phases:
    """Start of each phase on the PLC clock, and the free-roll power before brake-on (the mean of the
    free roll's last minutes, as `rig-daq run` takes it)."""

    starts: dict[Phase, float]
    free_roll_w: float
    held_speed_kmh: float
    held_force_n: float | None

    def at(self, clock_s: np.ndarray) -> np.ndarray:
        """The phase name of each time (idle before the first)."""
        order = sorted(self.starts.items(), key=lambda item: item[1])
        names = np.array([Phase.IDLE.value] + [p.value for p, _ in order], dtype=object)
        return names[np.searchsorted([t for _, t in order], clock_s, side="right")]


def _held(values: np.ndarray) -> float:
    """The level a quantity was held at: the median of its values above half its maximum."""
    return float(np.median(values[values > 0.5 * values.max()]))


def _settled(mask: np.ndarray, t: np.ndarray, settle_s: float, start: int = 0) -> int | None:
    """First index from ``start`` at which ``mask`` has held for ``settle_s``."""
    since = None
    for i in range(start, mask.size):
        if not mask[i]:
            since = None
            continue
        since = i if since is None else since
        if t[i] - t[since] >= settle_s:
            return i
    return None


def detect_phases(plc: Source, protocol: ProtocolConfig = PROTOCOL) -> Phases:
    t, speed, power = plc.clock_s, plc.values["speed_kmh"], plc.values["driving_power_w"]
    force = plc.values.get("axle_force_n")
    path = plc.files[0]
    if speed.max() < 2 * protocol.speed_tolerance_kmh:
        raise LegacyFileError(path, "the wheel never turned (speed stays near 0): not a test's PLC log")
    v_held = _held(speed)
    moving = np.flatnonzero(speed > protocol.speed_tolerance_kmh)
    starts: dict[Phase, float] = {}
    f_held = None
    if force is not None and force.max() > 0:
        f_held = _held(force)
        loaded = np.flatnonzero(force > LOAD_STARTED * f_held)
        if loaded.size:
            starts[Phase.LOADING] = float(t[max(loaded[0] - 1, 0)])
    starts[Phase.SPIN_UP] = float(t[max(moving[0] - 1, 0)])
    at_speed = np.abs(speed - v_held) <= protocol.speed_tolerance_kmh
    free = _settled(at_speed, t, protocol.settle_s, int(moving[0]))
    if free is None:
        raise LegacyFileError(path, f"the wheel never held {v_held:.1f} km/h for {protocol.settle_s:g} s")
    starts[Phase.FREE_ROLL] = float(t[free])
    rolling = np.flatnonzero(at_speed[free:]) + free
    levels = power[rolling]
    low, high = np.percentile(levels, 5), np.percentile(levels, 95)
    crossing = rolling[levels > 0.5 * (low + high)]
    if high - low < 200.0 or crossing.size == 0:
        raise LegacyFileError(path, "no brake-on found: the driving power never steps up while the wheel is at "
                                    "speed (a free-roll-only test cannot be analysed)")
    up = int(crossing[0])
    before = (t >= t[up] - protocol.free_roll_average_min * 60) & (t < t[up]) & (np.arange(t.size) >= free)
    level = float(np.mean(power[before])) if before.any() else float(low)   # before the step, to size it
    step = float(np.median(power[up:up + 600])) - level
    on = up
    while on > free and power[on - 1] > level + STEP_STARTED * step:
        on -= 1
    # the loop answers a new setpoint within about a row: the step was asked for before the last low row
    starts[Phase.BRAKING] = float(t[on - 1] - 0.5 * (t[on] - t[on - 1]))
    after = np.flatnonzero((power[up:] < level + STEP_ENDED * step)
                           | (speed[up:] < v_held - protocol.speed_tolerance_kmh))
    if after.size:
        off = up + int(after[0])
        starts[Phase.STOPPING] = float(0.5 * (t[off - 1] + t[off]))   # the brake lets go at once
        still = speed[off:] <= protocol.speed_tolerance_kmh
        if f_held is not None:
            still &= force[off:] <= LOAD_STARTED * f_held
        done = np.flatnonzero(still)
        if done.size:
            starts[Phase.DONE] = float(t[off + int(done[0])])
    in_free = (t >= starts[Phase.FREE_ROLL]) & (t < starts[Phase.BRAKING])
    window = in_free & (t >= t[in_free][-1] - protocol.free_roll_average_min * 60)
    return Phases(starts, float(power[window].mean()), v_held, f_held)


def braking_power(plc: Source, phases: Phases, tyre_clock: np.ndarray | None, tyre_c: np.ndarray | None,
                  protocol: ProtocolConfig = PROTOCOL) -> tuple[np.ndarray, np.ndarray, dict]:
    """(braking_power_w, free_roll_power_w) per PLC row (NaN outside braking), and the loss fit used."""
    t, power = plc.clock_s, plc.values["driving_power_w"]
    on = phases.starts[Phase.BRAKING]
    off = phases.starts.get(Phase.STOPPING, np.inf)
    free = phases.starts[Phase.FREE_ROLL]
    free_roll_w = phases.free_roll_w
    tyre = np.full(t.size, np.nan)
    if tyre_clock is not None and tyre_clock.size:
        latest = np.searchsorted(tyre_clock, t, side="right") - 1   # the last image at or before each row
        tyre = np.where(latest >= 0, tyre_c[np.clip(latest, 0, None)], np.nan)
    fit = LossFit()
    fitted = (t >= free + LOSS_FIT_SKIP_S) & (t < on) & np.isfinite(tyre)
    for x, y in zip(tyre[fitted], power[fitted], strict=True):
        fit.add(float(x), float(y))
    slope = fit.slope()
    reference = tyre[np.searchsorted(t, on, side="right") - 1] if np.isfinite(tyre).any() else np.nan
    braking = (t >= on) & (t < off)
    losses = free_roll_losses_w(free_roll_w, slope, reference, tyre) if np.isfinite(reference) else np.nan
    losses = np.where(np.isfinite(losses), losses, free_roll_w)   # no tyre reading yet: the mean alone
    braking_w = np.where(braking, power - losses, np.nan)
    free_roll = np.where(braking, losses, np.nan)
    info = {"free_roll_power_w": round(free_roll_w, 2), "w_per_tyre_c": round(slope, 3),
            "reference_tyre_c": None if not np.isfinite(reference) else float(reference), "samples": fit.n}
    return braking_w, free_roll, info

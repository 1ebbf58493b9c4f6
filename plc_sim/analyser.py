"""Reading the simulator's wire log as a logic analyser's trace: the thermocouple values the
frames carried (decoded on the module's own DBC layout, as the reader does), the first sample
past a limit, and the S7 write that took the brake loop off (plc_sim.wire_log).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

from drivers.config import CanThermocoupleConfig
from drivers.s7.dbmap import COMMANDS
from drivers.thermocouples.canmod import module_layout


def frame_values(frames: Iterable[tuple[float, float, list[tuple[int, bytes]]]],
                 config: CanThermocoupleConfig) -> list[tuple[float, dict[str, float]]]:
    """(monotonic s, {thermocouple: °C as the frames carried it}) for each logged sample."""
    by_id = module_layout(config).by_id
    names = {connector: name for name, connector in config.channels.items()}
    out = []
    for mono, _, sent in frames:
        values = {}
        for frame_id, data in sent:
            for connector, temperature, _, _ in by_id[frame_id].decode(data):
                if connector in names:
                    values[names[connector]] = temperature
        out.append((mono, values))
    return out


def first_above(samples: Sequence[tuple[float, dict[str, float]]], name: str, limit: float,
                after_s: float = 0.0) -> float | None:
    """The monotonic time of the first sample of ``name`` above ``limit`` (None: none)."""
    return next((mono for mono, values in samples if mono >= after_s and values.get(name, -1e9) > limit), None)


def first_jump(samples: Sequence[tuple[float, dict[str, float]]], name: str, by_c: float,
               after_s: float = 0.0) -> float | None:
    """The first sample of ``name`` more than ``by_c``/2 above the one before it."""
    before = None
    for mono, values in samples:
        value = values.get(name)
        if mono >= after_s and before is not None and value is not None and value - before > by_c / 2:
            return mono
        before = value
    return None


def brake_released(writes: Iterable[tuple[float, bytes]], after_s: float) -> float | None:
    """The monotonic time of the first write to DB11 after ``after_s`` that took brake_loop_on
    from on to off (the release command as the PLC received it)."""
    was = None
    for mono, raw in writes:
        on = bool(COMMANDS.decode(raw)["brake_loop_on"])
        if mono >= after_s and was and not on:
            return mono
        was = on
    return None


def heartbeats(writes: Iterable[tuple[float, bytes]]) -> list[float]:
    """The monotonic times of the writes that changed the heartbeat word."""
    out, last = [], None
    for mono, raw in writes:
        beat = COMMANDS.decode(raw)["heartbeat"]
        if beat != last and last is not None:
            out.append(mono)
        last = beat
    return out


def alarm_at(alarms: Iterable[tuple[float, float, str]], bit: str, after_s: float = 0.0) -> float | None:
    return next((mono for mono, _, name in alarms if name == bit and mono >= after_s), None)


def first_export_above(exports: Iterable[tuple[float, float, str, Mapping[str, float]]], key: str, limit: float,
                       after_s: float = 0.0) -> float | None:
    """When the first export whose true ``key`` is above ``limit`` landed in the folder."""
    return next((mono for mono, _, _, targets in exports if mono >= after_s and targets[key] > limit), None)

"""What a technician asks for, checked before anything moves: wheel, power, durations, limits."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from rig_daq.config import (
    BRAKE_LIMIT_CEILING_C,
    PROTOCOL_BRAKE_LIMIT_C,
    PROTOCOL_TYRE_LIMIT_C,
    TYRE_LIMIT_CEILING_C,
    ProtocolConfig,
)
from rig_daq.schema import Limits
from rig_daq.thermal import all_wheels

OPERATOR_MAX_CHARS, NOTES_MAX_CHARS = 200, 4000
MIN_PHASE_S = 10.0   # longer than the PLC monitor's 5 s: a free roll always has driving-power samples


class RequestError(ValueError):
    """A test request that cannot run; lists every problem, changes nothing. ``fields``: each
    problem by the request field it is about (a form shows it next to that field)."""

    def __init__(self, message: str, fields: dict[str, str] | None = None) -> None:
        super().__init__(message)
        self.fields = fields or {}


@dataclass(frozen=True)
class TestRequest:
    wheel: str
    braking_power_w: float
    free_roll_h: float | None = None          # None: the config's (spec §2: 4 h)
    braking_h: float | None = None
    operator: str = ""
    notes: str = ""
    brake_limit_c: float | None = None        # None: the protocol's (rig.toml [protocol]); lower is allowed
    tyre_limit_c: float | None = None
    limit_override: str | None = None         # reason, required to raise a limit (logged)
    allow_warm_start: str | None = None       # reason to start on a wheel not yet cold (logged; left out of fits)
    specimen: str = ""                        # the wheel's identification: serial or specimen number (the report)

    __test__ = False  # not a pytest test class

    def as_dict(self) -> dict:
        return asdict(self)



def _finite(value: float | None) -> bool:
    return value is None or (isinstance(value, int | float) and math.isfinite(value))


def validate(request: TestRequest, protocol: ProtocolConfig) -> tuple[TestRequest, Limits]:
    """The request with its defaults filled in, and its limits; RequestError lists what is wrong."""
    problems: list[tuple[str, str]] = []
    if request.wheel not in all_wheels():
        problems.append(("wheel", f"unknown wheel {request.wheel!r}; choose from {', '.join(all_wheels())}"))
    p = request.braking_power_w
    if not _finite(p) or p is None or not 0 < p <= protocol.max_braking_power_w:
        problems.append(("braking_power_w",
                         f"braking power must be > 0 and <= {protocol.max_braking_power_w:g} W, got {p!r}"))
    free_roll = protocol.free_roll_h if request.free_roll_h is None else request.free_roll_h
    braking = protocol.braking_h if request.braking_h is None else request.braking_h
    for field, name, value in (("free_roll_h", "free-roll time", free_roll), ("braking_h", "braking time", braking)):
        if not _finite(value) or value is None or not MIN_PHASE_S / 3600 <= value <= 48:
            problems.append((field, f"{name} must be at least {MIN_PHASE_S:g} s ({MIN_PHASE_S / 3600:.4f} h) and "
                                    f"at most 48 h, got {value!r}"))
    warm = request.allow_warm_start
    if warm is not None and (not isinstance(warm, str) or not warm.strip() or len(warm) > OPERATOR_MAX_CHARS):
        problems.append(("allow_warm_start", f"allow_warm_start is the reason to start warm: text of 1 to "
                                             f"{OPERATOR_MAX_CHARS} characters, got {warm!r:.60}"))
    for name, text, most in (("operator", request.operator, OPERATOR_MAX_CHARS), ("notes", request.notes,
                                                                                NOTES_MAX_CHARS),
                             ("specimen", request.specimen, OPERATOR_MAX_CHARS)):
        if not isinstance(text, str) or len(text) > most:
            problems.append((name, f"{name} must be text of at most {most} characters, got {len(str(text))}"))
    brake = protocol.brake_limit_c if request.brake_limit_c is None else request.brake_limit_c
    tyre = protocol.tyre_limit_c if request.tyre_limit_c is None else request.tyre_limit_c
    reason = (request.limit_override or "").strip()
    for field, name, value, configured, ceiling in (
            ("brake_limit_c", "brake limit", brake, protocol.brake_limit_c, BRAKE_LIMIT_CEILING_C),
            ("tyre_limit_c", "tyre limit", tyre, protocol.tyre_limit_c, TYRE_LIMIT_CEILING_C)):
        if not _finite(value) or value <= 0:
            problems.append((field, f"{name} must be a positive temperature in °C, got {value!r}"))
        elif value > ceiling:
            problems.append((field, f"{name} {value:g} °C is above {ceiling:g} °C, which no override may pass"))
        elif value > configured and not reason:
            problems.append((field, f"{name} {value:g} °C is above the {configured:g} °C of the protocol: raising "
                                    "it needs an explicit override with a reason"))
    raised = not problems and (brake > PROTOCOL_BRAKE_LIMIT_C or tyre > PROTOCOL_TYRE_LIMIT_C)
    if raised:   # rig.toml's reason stands for what rig.toml raised; a request's own reason for the rest
        reason = reason or protocol.limits_override_reason.strip()
    if problems:
        raise RequestError("; ".join(m for _, m in problems), dict(problems))
    filled = TestRequest(request.wheel, float(p), float(free_roll), float(braking), request.operator, request.notes,
                         float(brake), float(tyre), request.limit_override, warm.strip() if warm else None,
                         request.specimen)
    return filled, Limits(float(brake), float(tyre), raised, reason if raised else None)

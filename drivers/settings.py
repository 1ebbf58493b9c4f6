"""Bounded settings: what each setting of rig.toml allows (`Bounds`, given with `setting`), and the
one builder of a section from its TOML table (`build_section`) that refuses anything else, naming
`[section].key`, the value and what is allowed. Written here rather than with pydantic so that each
refusal reads as the lab's own rig.toml key, and the sections stay frozen dataclasses the drivers
and the simulator share without a dependency of their own.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """A rig configuration that cannot be used, naming the key."""


@dataclass(frozen=True)
class Bounds:
    """What a value may be: a range (each end closed or open, None for none) or a set of choices. A
    setting's (`setting`, checked by `build_section`), and a setpoint's (`SetpointRanges`, `check`)."""

    low: float | None = None
    high: float | None = None
    unit: str = ""
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] = ()

    def words(self) -> str:
        if self.choices:
            return "one of " + ", ".join(self.choices)
        unit = f" {self.unit}" if self.unit else ""
        if self.high is None:
            return f"{'>' if self.low_open else '>='} {self.low:g}{unit}"
        if self.low is None:
            return f"{'<' if self.high_open else '<='} {self.high:g}{unit}"
        return f"{'(' if self.low_open else '['}{self.low:g}, {self.high:g}{')' if self.high_open else ']'}{unit}"

    def check(self, name: str, value: float) -> float:
        """A setpoint ``name`` as a float; ValueError for a value that is not a finite number or out of bounds."""
        if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
            raise ValueError(f"{name} must be a finite number of {self.unit}, got {value!r}")
        if not self.admits(value):
            raise ValueError(f"{name} {value:g} {self.unit} is outside the rig limits {self.words()}")
        return float(value)

    def admits(self, value: Any) -> bool:
        if self.choices:
            return value in self.choices
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            return False
        return not (self.high is not None and (value >= self.high if self.high_open else value > self.high))


def setting(default: Any, low: float | None = None, high: float | None = None, unit: str = "", *,
            low_open: bool = False, high_open: bool = False, choices: tuple[str, ...] = ()) -> Any:
    """A dataclass field with what it allows (`build_section` checks it)."""
    return field(default=default, metadata={"allowed": Bounds(low, high, unit, low_open, high_open, choices)})


def texts(most: int = 20) -> Any:
    """A list of words in rig.toml (addresses, URLs), kept as a tuple of at most ``most`` strings."""
    return field(default=(), metadata={"texts": most})


def positive(default: float, unit: str, high: float | None = None) -> Any:
    """A setting that must be > 0 (an interval, a hold time, a rate), and at most ``high``."""
    return setting(default, 0.0, high, unit, low_open=True)


def check_value(key: str, value: Any, rule: Bounds | None) -> None:
    """ConfigError naming ``key`` (as [section].key), the value and what is allowed."""
    if rule is None or value is None or rule.admits(value):
        return
    shown = f"{value:g} {rule.unit}".rstrip() if isinstance(value, int | float) else repr(value)
    raise ConfigError(f"{key} = {shown}: must be {rule.words()}")


def build_section(cls: type, raw: dict[str, Any], where: str) -> Any:
    """An instance of the dataclass ``cls`` from a TOML table; ConfigError names a bad key as [where].key.

    Types first, then each setting's `Bounds`, then the section's own ``check()`` (rules across keys)."""
    if not isinstance(raw, dict):
        raise ConfigError(f"[{where}] must be a table")
    # a key that is a Python word ("from") is the field of its name and an underscore ("from_")
    raw = {(f"{k}_" if f"{k}_" in {f.name for f in dataclasses.fields(cls)} else k): v for k, v in raw.items()}
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = set(raw) - set(known)
    if unknown:
        raise ConfigError(f"unknown key(s) {', '.join(sorted(unknown))} in [{where}]; "
                          f"valid: {', '.join(known)}")
    values: dict[str, Any] = {}
    default = cls()
    for name, value in raw.items():
        current = getattr(default, name)
        key = f"[{where}].{name}"
        if dataclasses.is_dataclass(current) and not isinstance(current, Bounds):   # a table: [where.name]
            values[name] = build_section(type(current), value, f"{where}.{name}")
            continue
        if "texts" in known[name].metadata:
            most = known[name].metadata["texts"]
            if not (isinstance(value, list) and len(value) <= most and all(isinstance(v, str) and v for v in value)):
                raise ConfigError(f"{key} must be a list of at most {most} non-empty strings, got {value!r}")
            values[name] = tuple(value)
            continue
        if isinstance(current, Bounds):   # a range in rig.toml: [low, high]
            if not (isinstance(value, list) and len(value) == 2 and all(isinstance(v, int | float) for v in value)
                    and value[0] <= value[1]):
                raise ConfigError(f"{key} must be [low, high] in {current.unit}, got {value!r}")
            if not all(math.isfinite(v) and v >= 0 for v in value):
                raise ConfigError(f"{key} must be finite and >= 0 {current.unit}, got {value!r}")
            values[name] = Bounds(float(value[0]), float(value[1]), current.unit)
        elif isinstance(current, tuple):
            values[name] = _tuple_like(current, value, key)
        elif current is None:  # optional values: numbers (camera overrides) or text (token)
            hint = dataclasses.fields(cls)[[f.name for f in dataclasses.fields(cls)].index(name)].type
            if "str" in str(hint):
                if not isinstance(value, str):
                    raise ConfigError(f"{key} must be a str, got {value!r}")
                values[name] = value
                continue
            values[name] = _number(key, value, float)
        elif isinstance(current, bool | str | dict):
            if not isinstance(value, type(current)):
                raise ConfigError(f"{key} must be a {type(current).__name__}, got {value!r}")
            # a table's keys are each optional: merged over the defaults, and "" takes a default key out
            values[name] = {k: v for k, v in {**current, **value}.items() if v != ""} \
                if isinstance(current, dict) else value
        elif isinstance(current, int | float):
            values[name] = _number(key, value, type(current))
        else:
            values[name] = value
        check_value(key, values[name], known[name].metadata.get("allowed"))
    section = dataclasses.replace(default, **values)
    check = getattr(section, "check", None)
    if check is not None:
        check(where)
    return section


def _number(key: str, value: Any, kind: type) -> float | int:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{key} must be a number, got {value!r}")
    if kind is int and not float(value).is_integer():
        raise ConfigError(f"{key} must be a whole number, got {value!r}")
    return kind(value)


def _tuple_like(template: tuple, value: Any, key: str) -> tuple:
    def shape(t: Any) -> Any:
        return [shape(x) for x in t] if isinstance(t, tuple) else "int"

    def convert(t: Any, v: Any) -> Any:
        if isinstance(t, tuple):
            if not isinstance(v, list) or len(v) != len(t):
                raise ConfigError(f"{key} must look like {shape(template)}, got {value!r}")
            return tuple(convert(a, b) for a, b in zip(t, v, strict=True))
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise ConfigError(f"{key} must hold non-negative pixel integers, got {value!r}")
        return v

    return convert(template, value)


def build_document(cls: type[T], raw: dict[str, Any]) -> T:
    """A dataclass of sections (each a dataclass) from a parsed TOML document; unknown sections refused."""
    defaults = cls()
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = set(raw) - set(names)
    if unknown:
        raise ConfigError(f"unknown section(s) {', '.join(sorted(unknown))}; valid: {', '.join(names)}")
    sections = {name: build_section(type(getattr(defaults, name)), raw[name], name) for name in raw}
    return dataclasses.replace(defaults, **sections)


def load_toml(path: str | Path, what: str, parse: Callable[[dict[str, Any]], T]) -> T:
    """``parse`` of a TOML file; a missing file, bad TOML or a bad key is a ConfigError naming the file."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{what} {path} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{what} {path} is not valid TOML: {exc}") from None
    try:
        return parse(raw)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None

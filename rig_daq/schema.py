"""The run folder, described once: every file's columns (name, unit, dtype, meaning, origin) and
run.json's keys (`RunMeta`).

The CSV writer, the importer, recovery, the service, the dashboard, the check's disk estimate and
the analysis read this; README's "The run folder" section is rendered from it (`markdown()`), and
`rig-daq schema` prints it. The PLC's columns come from the DB12 map (`drivers.s7.dbmap`), not a
list of their own. Adding a column is one edit here.

Versions: 1 is every folder written before run.json carried ``schema_version``; 2 adds the key,
``source`` and ``rig``; 3 makes ``started_by`` and ``aborted_by`` a name and a role apart. Older
folders read as they are (`RunMeta.from_json`).
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from typing import Any, Literal

from drivers.s7.dbmap import MEASUREMENTS
from drivers.thermocouples import THERMOCOUPLES, TcStatus

SCHEMA_VERSION = 3
Dtype = Literal["float64", "int64", "bool", "string"]
# characters a cell of each kind takes in the CSV, as the run folder writes it (the disk estimate)
_WIDTH = {"float64": 9, "int64": 2, "bool": 1, "string": 9}   # 2512.3456 · -1 · 0/1 · free-roll


@dataclass(frozen=True)
class Column:
    """One column of a run-folder CSV."""

    name: str
    unit: str            # "" for a count, a flag or text
    dtype: Dtype
    description: str
    origin: str          # where the value comes from: a wire, a driver, a computation
    width: int = 0       # typical characters in a cell (0: the dtype's)
    label: str = ""      # its name on a plot or a page ("tyre avg (L1)"); "" for the column's name

    @property
    def shown(self) -> str:
        """How plots and pages name the column."""
        return self.label or self.name

    @property
    def chars(self) -> int:
        return self.width or _WIDTH[self.dtype]

    def as_json(self) -> dict[str, str]:
        return {"name": self.name, "unit": self.unit, "dtype": self.dtype, "description": self.description,
                "origin": self.origin}


@dataclass(frozen=True)
class FileSchema:
    """One CSV of the run folder: what a row is, how often one is written, its columns in order."""

    name: str
    description: str
    rows: str                          # in words: "10 a second", "one per camera image"
    rows_per_s: float | None           # None: as the camera's interval or events happen
    columns: tuple[Column, ...]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.columns)

    def column(self, name: str) -> Column:
        for c in self.columns:
            if c.name == name:
                return c
        raise KeyError(f"{self.name} has no column {name!r}; columns: {', '.join(self.names)}")

    def row_chars(self) -> int:
        """Characters of a typical row: every cell, its separator or newline."""
        return sum(c.chars + 1 for c in self.columns)


_TIME = (Column("t_s", "s", "float64", "seconds since the start of the run, on the run's one clock",
                "the clock (real, or the simulator's)", width=9),
         Column("utc", "", "string", "the sample's UTC time (ISO 8601, ms): the run's start on the wall clock plus "
                "t_s, so on a simulated clock it runs at simulated pace (run.json's ended_utc is the wall clock)",
                "computed from t_s", width=24))

_S7_TYPES = {"REAL": "float64", "INT": "int64", "UINT": "int64", "DINT": "int64", "UDINT": "int64", "BOOL": "bool"}
# DB12 fields the run folder does not log: the heartbeat echo and the scan counter feed the monitors only
_PLC_NOT_LOGGED = ("heartbeat_echo", "scan_count")
_PLC_LABELS = {"speed_kmh": "speed", "axle_force_n": "axle load", "driving_power_w": "driving power"}
# columns the service adds to DB12's, and after which DB12 field each goes
_PLC_COMPUTED = {
    "driving_power_w": (
        Column("braking_power_w", "W", "float64", "braking power: driving power less the free-roll losses now "
               "(empty outside braking)", "computed: driving_power_w − free_roll_power_w", label="braking power"),
        Column("free_roll_power_w", "W", "float64", "free-roll losses now: the free roll's closing mean moved along "
               "the losses' fitted dependence on tyre temperature (empty outside braking)",
               "computed: protocol.losses (spec §2)")),
}


def _plc_columns() -> tuple[Column, ...]:
    columns = [*_TIME, Column("phase", "", "string", "the test's phase when the row was taken",
                              "rig-daq: the sequence")]
    for f in MEASUREMENTS.fields:
        if f.name in _PLC_NOT_LOGGED:
            continue
        where = f"{f.offset}.{f.bit}" if f.kind == "BOOL" else str(f.offset)
        columns.append(Column(f.name, f.unit, _S7_TYPES[f.kind], f.doc,
                              f"PLC: DB{MEASUREMENTS.number} {MEASUREMENTS.name}.{f.name} ({f.kind} at byte {where})",
                              label=_PLC_LABELS.get(f.name, "")))
        columns.extend(_PLC_COMPUTED.get(f.name, ()))
    return tuple(columns)


_TC_SOURCE = "thermocouple source: CANmod.temp frames over CAN, or NI SCXI-1102 through DAQmx ([protocol] " \
             "thermocouple_source)"
_TC_STATUSES = ", ".join([s.value for s in TcStatus] + ["missing", "absent"])

FILES: dict[str, FileSchema] = {f.name: f for f in (
    FileSchema("plc.csv", "the PLC's measurements (DB12 RIG_ACT) and the braking power", "one a second", 1.0,
               _plc_columns()),
    FileSchema("thermocouples.csv", "the J-type thermocouples, cold-junction compensated", "ten a second", 10.0, (
        *_TIME,
        *(Column(f"{n}_c", "°C", "float64", f"{n} thermocouple temperature", _TC_SOURCE, label=n)
          for n in THERMOCOUPLES),
        *(Column(f"{n}_status", "", "string", f"{n} channel status: {_TC_STATUSES}",
                 "the source's status, then rig-daq's health checks (stale, frozen, jump)", width=2)
          for n in THERMOCOUPLES),
        Column("cold_junction_c", "°C", "float64", "cold-junction temperature of the terminal block or module",
               _TC_SOURCE))),
    FileSchema("thermal.csv", "the thermal camera's statistics of each export", "one per camera image", None, (
        *_TIME,
        Column("file", "", "string", "the image kept in the run folder (empty when the disk had no room for it)",
               "rig-daq: the export ingested", width=19),
        Column("tyre_avg_c", "°C", "float64", "average tyre temperature: mean along line L1 (bead → tread)",
               "camera export, [camera] line_l1", label="tyre avg (L1)"),
        Column("tyre_max_c", "°C", "float64", "maximum tyre temperature: mean of region A1 (hottest band near the "
               "bead)", "camera export, [camera] region_a1", label="tyre max (A1)"),
        Column("rim_c", "°C", "float64", "rim temperature: mean of region A2 (outer rim edge)",
               "camera export, [camera] region_a2", label="rim (A2)"))),
    FileSchema("loadcell.csv", "the SIWAREX WP231 load cell", "one a second", 1.0, (
        *_TIME,
        Column("axle_force_n", "N", "float64", "axle force measured by the RLC5000 load cell",
               "WP231 over Modbus TCP ([loadcell] register map)"),
        Column("ok", "", "bool", "1 when the load cell answered", "the Modbus read"))),
    FileSchema("events.csv", "what happened, in words", "one per event", None, (
        *_TIME,
        Column("kind", "", "string", "phase, info, warning, gap, drill, limit, fault or operator",
               "rig-daq", width=5),
        Column("message", "", "string", "the event in words", "rig-daq", width=60))),
)}

OTHER_FILES = {
    "run.json": "the run's identity, setpoints, limits, outcome and times (keys below); replaced atomically",
    "camera/": "the camera exports the run ingested (hard links where the disk allows)",
    "run.lock": "the pid of the process running the test; gone when the run ends",
    "run.reserve": "disk space held back for a safe stop's records; given up when the disk fills or the run ends",
    "run.log": "what the libraries under the drivers logged during the run (python-snap7, pymodbus, python-can), "
               "UTC wall time; only when they said something",
}


# -- run.json ----------------------------------------------------------------------------------
def _key(doc: str, default: Any = None, *, optional: bool = False) -> Any:
    """A run.json key with its meaning; ``optional`` keys are left out of run.json while None."""
    if isinstance(default, dict | list) or dataclasses.is_dataclass(default):
        factory = (lambda: type(default)()) if dataclasses.is_dataclass(default) else \
            (lambda: type(default)(default))
        return field(default_factory=factory, metadata={"doc": doc, "optional": optional})
    return field(default=default, metadata={"doc": doc, "optional": optional})


def _from(cls: type, data: Any) -> Any:
    """A small table of run.json as ``cls``; keys it does not have are left out (a newer writer's)."""
    if data is None or isinstance(data, cls):
        return data
    if isinstance(data, str) and cls is Person:
        return Person.from_label(data)
    names = {f.name for f in dataclasses.fields(cls)}
    return cls(**{k: v for k, v in dict(data).items() if k in names})


@dataclass(frozen=True)
class Setpoints:
    """What the test held: the PLC's setpoints and the braking power asked for."""

    speed_kmh: float | None = None
    axle_force_n: float | None = None
    braking_power_w: float | None = None
    free_roll_power_w: float | None = None          # found at the end of the free roll
    driving_power_setpoint_w: float | None = None   # their sum, held while braking


@dataclass(frozen=True)
class Durations:
    """The phases' planned lengths (h)."""

    free_roll: float | None = None
    braking: float | None = None


@dataclass(frozen=True)
class Limits:
    """The limits in force (°C); ``raised`` above the protocol's, with ``override`` its reason."""

    brake_c: float | None = None
    tyre_c: float | None = None
    raised: bool = False
    override: str | None = None


@dataclass(frozen=True)
class Person:
    """Who started or stopped a test: a name and, for the service's users, a role."""

    name: str
    role: str | None = None   # viewer, operator or admin; None for the login that ran `rig-daq run`

    @property
    def label(self) -> str:
        """How events.csv names the person: "t.ndlovu (operator)"."""
        return self.name if self.role is None else f"{self.name} ({self.role})"

    @classmethod
    def from_label(cls, text: str) -> Person:
        """A version-2 run.json's one string ("otto (operator)", or a login name)."""
        match = re.fullmatch(r"(.*) \((viewer|operator|admin)\)", text)
        return cls(match.group(1), match.group(2)) if match else cls(text)


_TABLES = {"setpoints": Setpoints, "durations_h": Durations, "limits": Limits, "started_by": Person,
           "aborted_by": Person}


@dataclass
class RunMeta:
    """run.json, typed. Every writer builds one of these and every reader gets one (`from_json`)."""

    id: str = _key("the run's id: its folder's name")
    schema_version: int = _key("version of this description the folder was written to (none: 1)", SCHEMA_VERSION)
    source: str = _key("where the data comes from: rig, simulated, imported or synthetic", "rig")
    rig: str = _key("the rig's name ([rig] name, --rig; default the host name): its folder in the store", "")
    lab: str | None = _key("the laboratory ([rig] lab), as the test report names it", optional=True)
    operator: str = _key("the person at the rig (typed at the start)", "")
    specimen: str = _key("the wheel's identification, its serial or specimen number (typed at the start)", "")
    started_by: Person | None = _key("who started the test: name, and role for the service's signed-in users "
                                     "(null role: the login that ran `rig-daq run`)", optional=True)
    aborted_by: Person | None = _key("who asked for the safe stop, when a person did (REST abort, Ctrl-C): name "
                                     "and role", optional=True)
    notes: str = _key("free text", "")
    wheel: str = _key("wheel configuration (rig-daq model params --wheel …)", "")
    setpoints: Setpoints = _key("speed_kmh, axle_force_n, braking_power_w, free_roll_power_w (found at the end of "
                                "the free roll), driving_power_setpoint_w (their sum, held while braking)",
                                Setpoints())
    durations_h: Durations = _key("free_roll and braking: the phases' planned lengths (h)", Durations())
    limits: Limits = _key("brake_c and tyre_c in force; raised (above the protocol's) and override (its reason)",
                          Limits())
    software_version: str = _key("rig-daq's version", "")
    phase: str = _key("the phase now (the last one when the run ended)", "idle")
    ambient_c: float | None = _key("ambient temperature (°C): the cold junction at the checks")
    started_utc: str | None = _key("start, UTC on the wall clock")
    ended_utc: str | None = _key("end, UTC on the wall clock (null while running)")
    outcome: str = _key("running, completed, aborted, interrupted or imported", "running")
    abort_reason: str | None = _key("why the run stopped early, in words")
    abort_t_s: float | None = _key("t_s of the stop")
    clock: str | None = _key("real, simulated or synthetic", optional=True)
    config: str | None = _key("the rig.toml the run used", optional=True)
    simulator: dict | None = _key("the simulator's options (simulated runs)", optional=True)
    plant: str | None = _key("the simulator's thermal physics a simulated or synthetic run came from: "
                             "lumped (the model itself) or physical (a plant that is not the model, "
                             "docs/physical-plant.md)", optional=True)
    drills: list | None = _key("fault drills KIND@WHEN asked for (simulated runs)", optional=True)
    drills_fired: list | None = _key("each drill fired: fault, t_s and spoils (the columns whose values it made "
                                     "wrong from then on; the fit leaves such a run out)", optional=True)
    camera: dict | None = _key("line_l1 [[x, y], [x, y]], region_a1 and region_a2 [x, y, width, height] (pixels), "
                               "emissivity and reflected_c (null: each file's own): what thermal.csv was read with",
                               optional=True)
    free_roll_losses: dict | None = _key("w_per_tyre_c, reference_tyre_c, samples: the losses' fit over the free "
                                         "roll", optional=True)
    calibration: dict | None = _key("each instrument's calibration as rig.toml's [calibration] gave it at the start: "
                                    "shoe, beam, bolt, camera, loadcell, each {reference, due}", optional=True)
    warm_start: dict | None = _key("a start on a wheel not yet cold (`allow_warm_start`): reason, channel (the hottest "
                                   "thermocouple), temperature_c, above_ambient_c, start_within_c; the fit leaves "
                                   "such runs out unless asked", optional=True)
    plan: dict | None = _key("the test plan and cell the run was started for (`rig-daq run --plan`): name, wheel, "
                             "power_w, repeat, cell (its place, from 1) and cells (how many the plan has)",
                             optional=True)
    prediction_at_brake_on: dict | None = _key("the model's estimate at brake-on (not a safety function)",
                                               optional=True)
    ambient_from: str | None = _key("how the ambient was found (imported runs)", optional=True)
    imported: dict | None = _key("at_utc, originals (path, bytes, sha256), offsets, map, timezone, warnings "
                                 "(imported runs)", optional=True)
    extra: dict = field(default_factory=dict, repr=False, compare=False,
                        metadata={"doc": "", "optional": True, "internal": True})   # a newer writer's keys, kept

    def __post_init__(self) -> None:
        for key, cls in _TABLES.items():
            setattr(self, key, _from(cls, getattr(self, key)))

    def as_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in _fields():
            value = getattr(self, f.name)
            if value is None and f.metadata["optional"]:
                continue
            out[f.name] = dataclasses.asdict(value) if dataclasses.is_dataclass(value) else value
        return {**self.extra, **out}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> RunMeta:
        """A run.json as read: what version 1 left out filled in (schema_version 1, the source, rig
        "unnamed"), version 2's "name (role)" strings as a Person, keys this version lacks kept aside."""
        data = dict(data)
        if "schema_version" not in data:
            source = "imported" if data.get("source") == "imported" else \
                {"simulated": "simulated", "synthetic": "synthetic"}.get(data.get("clock"), "rig")
            data = {"rig": "unnamed", **data, "schema_version": 1, "source": source}
        known = set(cls.keys())
        tables = {k: v for k, v in data.items() if k in _TABLES and not isinstance(v, dict | str | None)}
        if tables:
            raise ValueError(f"run.json's {', '.join(tables)} is not a table")
        return cls(**{k: v for k, v in data.items() if k in known},
                   extra={k: v for k, v in data.items() if k not in known})

    def simulated_plant(self) -> str | None:
        """The simulator's plant behind the run (None for a rig's or an imported run); runs from
        before run.json named it were the lumped plant's, the only one then."""
        if self.plant:
            return self.plant
        return "lumped" if self.clock in ("simulated", "synthetic") else None

    def change(self, **changes: Any) -> None:
        """Set run.json's keys (KeyError for a key RunMeta lacks); tables may be given as dicts."""
        self.check_keys(changes)
        for key, value in changes.items():
            setattr(self, key, _from(_TABLES[key], value) if key in _TABLES else value)

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        return tuple(f.name for f in _fields())

    @classmethod
    def check_keys(cls, keys: Any) -> None:
        unknown = sorted(set(keys) - set(cls.keys()))
        if unknown:
            raise KeyError(f"run.json has no key {', '.join(unknown)} (rig_daq/schema.py RunMeta describes it)")


def _fields() -> tuple[dataclasses.Field, ...]:
    """run.json's keys: RunMeta's fields but the one that keeps a newer writer's keys."""
    return tuple(f for f in dataclasses.fields(RunMeta) if not f.metadata.get("internal"))


# -- rendering ---------------------------------------------------------------------------------
def describe() -> dict[str, Any]:
    """What `rig-daq schema --json` prints."""
    return {"schema_version": SCHEMA_VERSION,
            "files": {name: [c.as_json() for c in f.columns] for name, f in FILES.items()},
            "rows": {name: f.rows for name, f in FILES.items()},
            "other_files": dict(OTHER_FILES),
            "run_json": {f.name: {"type": _type_name(f.type), "description": f.metadata["doc"]}
                         for f in _fields()}}


def _type_name(hint: Any) -> str:
    text = str(hint)
    for name, cls in {c.__name__: c for c in _TABLES.values()}.items():   # a small table: its keys
        text = text.replace(name, "{" + ", ".join(f.name for f in dataclasses.fields(cls)) + "}")
    return text.replace("None", "null").replace(" | ", " or ")


def markdown() -> str:
    """README's description of the run folder."""
    lines = [f"Schema version {SCHEMA_VERSION} (`rig-daq schema --json` prints it). Besides the CSVs below, a "
             "folder holds:", ""]
    lines += [f"- `{name}`: {what}" for name, what in OTHER_FILES.items()]
    for f in FILES.values():
        lines += ["", f"`{f.name}`: {f.description}, {f.rows}.", "",
                  "| column | unit | dtype | what it is | from |", "|---|---|---|---|---|"]
        lines += [f"| `{c.name}` | {c.unit} | {c.dtype} | {c.description} | {c.origin} |" for c in f.columns]
    lines += ["", "`run.json`:", "", "| key | type | what it is |", "|---|---|---|"]
    lines += [f"| `{f.name}` | {_type_name(f.type)} | {f.metadata['doc']} |" for f in _fields()]
    return "\n".join(lines)


def units() -> dict[str, str]:
    """Every numeric column's unit by name (the service's readings, the dashboard's labels)."""
    return {c.name: c.unit for f in FILES.values() for c in f.columns if c.unit and c.dtype == "float64"}


def labels() -> dict[str, str]:
    """The columns that have a name of their own on plots and pages ("tyre avg (L1)"), by column name
    (a page shows any other by its column name)."""
    return {c.name: c.label for f in FILES.values() for c in f.columns if c.label}

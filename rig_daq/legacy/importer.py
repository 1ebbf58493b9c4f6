"""`rig-daq import`: the old rig's files of one test → one run folder in our format.

Everything is read and checked before anything is written; the folder is built under a hidden
name and renamed into place, so a refused import leaves nothing behind.
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from drivers.thermocouples import THERMOCOUPLES
from rig_daq import __version__
from rig_daq.config import ProtocolConfig, check_rig_name, default_rig_name
from rig_daq.protocol.phases import Phase
from rig_daq.runfolder import COLUMNS, RUN_JSON, utc_iso, write_json
from rig_daq.schema import RunMeta
from rig_daq.thermal import tested_wheels

from .align import Estimate, camera_offset, thermocouple_offset
from .camera import read_camera
from .mapping import load_map
from .phases import Phases, braking_power, detect_phases
from .plc_log import read_plc_log
from .sources import LegacyFileError, Source
from .thermocouples import read_thermocouples

SOURCES = ("thermocouples", "camera")   # the PLC log is the reference clock
WARN_OFFSET_S = 30.0
DISAGREE_S = 5.0                        # a given offset this far from the data's is pointed out
CLOCK_SPAN_S = 1800.0                   # a camera with a clock is searched this far either side


@dataclass
class ImportRequest:
    wheel: str
    braking_power_w: float
    plc: Path
    out: Path
    thermocouples: list[Path] = field(default_factory=list)
    camera: list[Path] = field(default_factory=list)
    map_path: Path | None = None
    offsets: dict[str, float] = field(default_factory=dict)
    operator: str = ""
    notes: str = ""
    ambient_c: float | None = None
    rig: str = ""                      # the old rig's name in the store ("" : this machine's host name)


def parse_offsets(items: list[str]) -> dict[str, float]:
    """``SOURCE=SECONDS`` items (thermocouples, camera) → {source: seconds}; ValueError says what is wrong."""
    out = {}
    for item in items:
        name, _, value = item.partition("=")
        if name not in SOURCES:
            raise ValueError(f"--offset {item!r}: the source must be one of {', '.join(SOURCES)} (the PLC log "
                             "is the reference clock)")
        try:
            out[name] = float(value)
        except ValueError:
            raise ValueError(f"--offset {item!r}: {value!r} is not a number of seconds") from None
        if not math.isfinite(out[name]):
            raise ValueError(f"--offset {item!r}: not a finite number of seconds")
    return out


def _sha256(path: Path) -> str:
    with path.open("rb") as handle:
        return hashlib.file_digest(handle, "sha256").hexdigest()


OUTSIDE_PLC_LOG_S = 86400.0   # a source reaching further than a day beyond the PLC log holds another test


def _check_overlap(source: Source, offset: float, plc: Source) -> None:
    """The source lies over the PLC log: not beside it, nor reaching a day past it (a log that holds
    another day's segment as well; aligning over such a span would take memory by the year)."""
    low, high = float(source.clock_s[0] - offset), float(source.clock_s[-1] - offset)
    start, end = float(plc.clock_s[0]), float(plc.clock_s[-1])
    if high < start or low > end or low < start - OUTSIDE_PLC_LOG_S or high > end + OUTSIDE_PLC_LOG_S:
        when = lambda s: datetime.fromtimestamp(s, UTC).strftime("%Y-%m-%d %H:%M:%S UTC")  # noqa: E731
        raise LegacyFileError(source.files[0], f"its {source.kind} ({when(low)} … {when(high)}) do not overlap the PLC "
                                               f"log ({when(plc.clock_s[0])} … {when(plc.clock_s[-1])}): another "
                                               "test's file, or a clock hours off (give --offset or set "
                                               "[clock].timezone in legacy.toml)")


def import_test(request: ImportRequest, say: Callable[[str], None] = lambda _: None) -> tuple[Path, dict[str, Any]]:
    """Import one test; returns the run folder and its run.json. ValueError (LegacyFileError,
    ConfigError) for bad input, OSError for a disk that refuses; in both cases nothing is left."""
    if request.wheel not in tested_wheels():   # a CFRP rim is a what-if: no rig ever tested one
        raise ValueError(f"unknown wheel {request.wheel!r}; the old rig tested {', '.join(tested_wheels())}")
    if not (math.isfinite(request.braking_power_w) and request.braking_power_w > 0):
        raise ValueError(f"braking power must be a positive number of watts, got {request.braking_power_w!r}")
    for path in [request.plc, *request.thermocouples]:
        if not path.is_file():
            raise LegacyFileError(path, "does not exist or is not a file")
    legacy = load_map(request.map_path)
    protocol = ProtocolConfig()
    say(f"reading the PLC log {request.plc}")
    plc = read_plc_log(request.plc, legacy)
    phases = detect_phases(plc, protocol)
    brake_on = phases.starts[Phase.BRAKING]
    tc = cam = None
    if request.thermocouples:
        say(f"reading {len(request.thermocouples)} thermocouple file(s)")
        tc = read_thermocouples(request.thermocouples, legacy)
    if request.camera:
        say("reading the camera images")
        cam = read_camera(request.camera, legacy)
    say("finding the clock offsets")
    used, offsets, warnings = _align(plc, phases.free_roll_w, brake_on, tc, cam, request.offsets)
    say("aligning and writing the run folder")
    aligned = {"plc": plc.clock_s}
    for kind, source in (("thermocouples", tc), ("camera", cam)):
        if source is not None:
            aligned[kind] = source.clock_s - used[kind]
    t0 = min(float(times[0]) for times in aligned.values())
    tyre_clock = aligned.get("camera")
    braking_w, free_roll_w, losses = braking_power(plc, phases, tyre_clock,
                                                   cam.values["tyre_avg_c"] if cam is not None else None, protocol)
    ambient, ambient_from = request.ambient_c, "given"
    if ambient is None and tc is not None:   # the rig starts cold: at the lab's temperature
        first = aligned["thermocouples"] < aligned["thermocouples"][0] + 60.0
        ambient = float(np.mean([tc.values[n][first].mean() for n in tc.values]))
        ambient_from = "the thermocouples' first minute"
    for kind, source in (("thermocouples", tc), ("camera", cam)):
        if source is None:
            warnings.append(f"no {kind} given: `rig-daq analyze` needs them")
    started = datetime.fromtimestamp(t0, UTC)
    rig = check_rig_name(request.rig, "--rig") if request.rig else default_rig_name()
    run_id = f"{started:%Y%m%dT%H%M%SZ}-{rig}-{request.wheel}-{request.braking_power_w:g}W-imported"
    target = request.out / run_id
    if target.exists():
        raise ValueError(f"{target} exists already: this test was imported before (remove it to import again)")
    originals = [{"kind": kind, "path": str(path.resolve()), "bytes": path.stat().st_size, "sha256": _sha256(path)}
                 for kind, paths in (("plc", [plc.files[0]]), ("thermocouples", tc.files if tc else []),
                                     ("camera", cam.files if cam else [])) for path in paths]
    meta = RunMeta(
        id=run_id, source="imported", rig=rig, operator=request.operator, notes=request.notes, wheel=request.wheel,
        setpoints={"speed_kmh": round(phases.held_speed_kmh, 2),
                   "axle_force_n": None if phases.held_force_n is None else round(phases.held_force_n, 1),
                   "braking_power_w": request.braking_power_w, "free_roll_power_w": losses["free_roll_power_w"],
                   "driving_power_setpoint_w": round(losses["free_roll_power_w"] + request.braking_power_w, 2)},
        durations_h=_durations(phases.starts, float(plc.clock_s[-1])),
        # the protocol's limits, which the old rig's operator watched (rig-daq did not enforce them then)
        limits={"brake_c": protocol.brake_limit_c, "tyre_c": protocol.tyre_limit_c, "raised": False,
                "override": None},
        software_version=__version__, phase=Phase.DONE.value,
        ambient_c=None if ambient is None else round(ambient, 3), ambient_from=ambient_from,
        started_utc=utc_iso(started), ended_utc=utc_iso(datetime.fromtimestamp(
            max(float(times[-1]) for times in aligned.values()), UTC)),
        outcome="imported",
        free_roll_losses={k: losses[k] for k in ("w_per_tyre_c", "reference_tyre_c", "samples")},
        imported={"at_utc": utc_iso(datetime.now(UTC)), "originals": originals, "offsets": offsets,
                  "map": None if request.map_path is None else str(request.map_path.resolve()),
                  "timezone": legacy.clock.timezone, "warnings": warnings},
    ).as_json()
    partial = request.out / f".{run_id}.partial"
    try:
        _write_folder(partial, meta, t0, plc, phases, braking_w, free_roll_w, tc, cam, aligned, warnings)
        os.replace(partial, target)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    return target, meta


def _align(plc: Source, free_roll_w: float, brake_on: float, tc: Source | None, cam: Source | None,
           requested: dict[str, float]) -> tuple[dict[str, float], dict[str, dict[str, Any]], list[str]]:
    """(offset used per source: its clock − the PLC's, s; their run.json records; warnings)."""
    offsets: dict[str, dict[str, Any]] = {}
    used: dict[str, float] = {}
    warnings: list[str] = []
    if tc is not None:
        given = requested.get("thermocouples")
        _check_overlap(tc, given or 0.0, plc)
        found = thermocouple_offset(tc.clock_s, tc.values["shoe"], tc.values.get("beam"), plc.clock_s,
                                    plc.values["driving_power_w"] - free_roll_w, brake_on)
        used["thermocouples"], offsets["thermocouples"] = _offset(given, found, warnings, "thermocouples")
    if cam is not None:
        given = requested.get("camera")
        plc_start = float(plc.clock_s[0])
        if not cam.has_clock and given is not None:
            given = -(plc_start + given)   # given as "the first image was S s after the PLC log's first row"
        if cam.has_clock:
            _check_overlap(cam, given or 0.0, plc)
        found = Estimate(None, "no thermocouple log to align it with")
        if tc is not None:
            # a clockless export is taken to start within CLOCK_SPAN_S of the PLC log
            centre = 0.0 if cam.has_clock else -plc_start
            found = camera_offset(cam.clock_s, cam.values["rim_c"], cam.values["tyre_avg_c"],
                                  tc.clock_s - used["thermocouples"], tc.values["shoe"], brake_on,
                                  (centre - CLOCK_SPAN_S, centre + CLOCK_SPAN_S))
        if not cam.has_clock and given is None and found.offset_s is None:
            raise LegacyFileError(cam.files[0], f"CSV exports carry no capture time and it could not be found "
                                                f"({found.why}): give --offset camera=SECONDS, the first image's "
                                                "time after the PLC log's first row")
        used["camera"], offsets["camera"] = _offset(given, found, warnings, "camera", cam.has_clock, plc_start)
    return used, offsets, warnings


def _offset(given: float | None, found: Estimate, warnings: list[str], kind: str, clock: bool = True,
            plc_start: float = 0.0) -> tuple[float, dict[str, Any]]:
    """The offset to use (given, else found, else 0: the source's own clock) and its run.json record."""
    estimate = found.offset_s
    used = given if given is not None else estimate if estimate is not None else 0.0
    if not clock:   # CSV exports: their clock is the image count; say where the first image landed instead
        after = lambda value: None if value is None else round(-value - plc_start, 2)  # noqa: E731
        return used, {"clock": False, "how": found.why, "estimated_first_image_s": after(estimate),
                      "given_first_image_s": after(given), "first_image_after_plc_start_s": after(used)}
    record = {"clock": True, "how": found.why, "estimated_s": None if estimate is None else round(estimate, 2),
              "given_s": given, "used_s": round(used, 3)}
    if estimate is None and given is None:
        warnings.append(f"{kind}: the clock offset could not be found from the data ({found.why}); its own clock "
                        "is used")
    elif abs(used) > WARN_OFFSET_S:
        warnings.append(f"{kind}: its clock was {used:+.1f} s off the PLC's "
                        f"({'given' if given is not None else found.why})")
    if given is not None and estimate is not None and abs(given - estimate) > DISAGREE_S:
        warnings.append(f"{kind}: --offset {given:+.1f} s, the data suggest {estimate:+.1f} s")
    return used, record


def _durations(starts: dict[Phase, float], end: float) -> dict[str, float]:
    on, free = starts.get(Phase.BRAKING), starts.get(Phase.FREE_ROLL)
    off = starts.get(Phase.STOPPING, end)
    return {"free_roll": round((on - free) / 3600, 3) if on and free else 0.0,
            "braking": round((off - on) / 3600, 3) if on else 0.0}


def _frame(t_s: np.ndarray, clock: np.ndarray, columns: tuple[str, ...], data: dict[str, Any]) -> pd.DataFrame:
    """A run-folder table: t_s, utc as runfolder.utc_iso writes it (here for whole arrays), then ``columns``."""
    utc = np.datetime_as_string(np.round(clock * 1000).astype("int64").astype("datetime64[ms]"), unit="ms")
    frame = pd.DataFrame({"t_s": np.round(t_s, 3), "utc": np.char.add(utc, "Z")})
    for name in columns[2:]:
        frame[name] = data.get(name, None)
    return frame


def _write_csv(path: Path, frame: pd.DataFrame) -> None:
    frame.to_csv(path, index=False, float_format="%.4f", lineterminator="\n")


def _write_folder(folder: Path, meta: dict[str, Any], t0: float, plc: Source, phases: Phases, braking_w: np.ndarray,
                  free_roll_w: np.ndarray, tc: Source | None, cam: Source | None, aligned: dict[str, np.ndarray],
                  warnings: list[str]) -> None:
    folder.mkdir(parents=True)
    (folder / "camera").mkdir()
    names = phases.at(plc.clock_s)
    plc_data = {**plc.values, "phase": names, "braking_power_w": braking_w, "free_roll_power_w": free_roll_w}
    _write_csv(folder / "plc.csv", _frame(plc.clock_s - t0, plc.clock_s, COLUMNS["plc.csv"], plc_data))
    if tc is not None:
        clock = aligned["thermocouples"]
        data = {f"{n}_c": tc.values[n] for n in tc.values}
        for name in THERMOCOUPLES:   # the readers refuse empty cells; a junction the map leaves out is absent
            data[f"{name}_status"] = "ok" if name in tc.values else "absent"
        _write_csv(folder / "thermocouples.csv", _frame(clock - t0, clock, COLUMNS["thermocouples.csv"], data))
    else:
        _write_csv(folder / "thermocouples.csv", pd.DataFrame(columns=list(COLUMNS["thermocouples.csv"])))
    if cam is not None:
        clock = aligned["camera"]
        files = [f"camera/{name}" for name in cam.extra["image"]]
        _write_csv(folder / "thermal.csv", _frame(clock - t0, clock, COLUMNS["thermal.csv"],
                                                  {"file": files, **cam.values}))
        for path in cam.files:
            shutil.copy2(path, folder / "camera" / path.name)
    else:
        _write_csv(folder / "thermal.csv", pd.DataFrame(columns=list(COLUMNS["thermal.csv"])))
    _write_csv(folder / "loadcell.csv", pd.DataFrame(columns=list(COLUMNS["loadcell.csv"])))
    events = [(t0, "info", f"imported from the old rig's files by rig-daq {__version__}")]
    for kind, record in meta["imported"]["offsets"].items():
        where = (f"clock offset {record['used_s']:+.2f} s" if record["clock"]
                 else f"first image {record['first_image_after_plc_start_s']:+.2f} s after the PLC log's start")
        events.append((t0, "info", f"{kind}: {where} ({record['how']})"))
    events += [(t0, "warning", text) for text in warnings]
    events += [(when, "phase", phase.value) for phase, when in sorted(phases.starts.items(), key=lambda i: i[1])]
    events.sort(key=lambda e: e[0])
    clock = np.array([e[0] for e in events])
    _write_csv(folder / "events.csv", _frame(clock - t0, clock, COLUMNS["events.csv"],
                                             {"kind": [e[1] for e in events], "message": [e[2] for e in events]}))
    write_json(folder / RUN_JSON, meta)

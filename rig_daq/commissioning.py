"""`rig-daq check`: each configured device checked over its wire, a verdict and the next step.

What a technician runs on the first day at the rig and before each test. Nothing is written to
the rig: the PLC check writes the heartbeat only (the watchdog needs it anyway) and no setpoint.
"""

from __future__ import annotations

import math
import os
import shutil
import time
from dataclasses import asdict, dataclass, field, replace
from datetime import UTC, date, datetime
from pathlib import Path
from typing import Any

import numpy as np
from snap7.error import S7Error

from drivers.camera import read_export
from drivers.camera.flir import CameraFileError
from drivers.camera.regions import TyreGeometry, annotate
from drivers.loadcell import LoadCell
from drivers.loadcell.wp231 import decode_force_n
from drivers.s7 import PlcClient, PlcMapError, PlcUnavailable
from drivers.s7.dbmap import BLOCKS, COMMANDS
from drivers.thermocouples.canmod import MODULE_STATUS, module_layout, open_bus
from rig_daq.config import RigConfig
from rig_daq.protocol.cold_start import hottest_above
from rig_daq.schema import FILES

PUT_GET = ('in TIA Portal: the CPU > Properties > Protection & Security > Connection mechanisms > tick "Permit '
           'access with PUT/GET communication from remote partner", then download')
TEST_HOURS = 8.0                       # what an alpine-braking test writes: 4 h free roll + 4 h braking


@dataclass
class Finding:
    name: str
    ok: bool
    address: str
    detail: str
    next_step: str = ""
    values: dict[str, Any] = field(default_factory=dict)
    warning: bool = False   # passed, with something to see to (a calibration due)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _fail(name: str, address: str, detail: str, next_step: str, **values: Any) -> Finding:
    return Finding(name, False, address, detail, next_step, values)


# -- PLC ---------------------------------------------------------------------------------------
def check_plc(config: RigConfig, seconds: float = 3.0) -> Finding:
    """Through the test's own driver: what it raises, and the library error under it, become the advice."""
    cfg = config.plc
    address = f"{cfg.host}:{cfg.port} rack {cfg.rack} slot {cfg.slot}"
    plc = PlcClient(replace(cfg, reconnect_attempts=0), config.limits)
    try:
        plc.connect()
    except PlcUnavailable as exc:
        if isinstance(exc.__cause__, S7Error):
            return _fail("PLC", address, str(exc), "a CPU 1212C takes rack 0, slot 1: set [plc] rack and slot")
        return _fail("PLC", address, str(exc), "check the Ethernet cable and switch, the PLC's IP address (TIA: "
                     "PROFINET interface) and that this PC is on the same subnet")
    except PlcMapError as exc:           # connecting reads DB10 already
        return _fail("PLC", address, str(exc), _s7_advice(exc.__cause__, COMMANDS))
    try:
        sizes = {}
        for block in BLOCKS:
            try:
                plc.read_block(block)
            except PlcMapError as exc:
                return _fail("PLC", address, str(exc), _s7_advice(exc.__cause__, block))
            sizes[f"DB{block.number}"] = block.size
        return _heartbeat(plc, address, sizes, seconds)
    finally:
        plc.close()


def _s7_advice(exc: BaseException | None, block: Any) -> str:
    text = str(exc)
    code = getattr(exc, "error_code", None)
    if code in (0x8104, 0x8500, 0x8703) or "function not available" in text.lower():
        return f"the PLC refuses remote reads: {PUT_GET}"
    if "(0x0a)" in text:
        return (f"DB{block.number} is not in the PLC program: import the sources `rig-daq plc export` writes, set "
                f"the block number to {block.number} and download")
    if "(0x05)" in text:
        return (f"DB{block.number} is smaller than the map's {block.size} bytes, or optimised: regenerate it from "
                "`rig-daq plc export` (Optimized block access off) and download")
    return f"see the PLC's diagnostic buffer; the map needs DB{block.number} of {block.size} bytes, not optimised"


def _heartbeat(plc: PlcClient, address: str, sizes: dict[str, int], seconds: float) -> Finding:
    """Beat the heartbeat until DB12's echo follows, and see its scan counter move."""
    start = plc.read_measurements()
    end = time.monotonic() + seconds
    followed, value, now = False, None, start
    while time.monotonic() < end and not followed:
        value = plc.beat()
        time.sleep(0.2)
        now = plc.read_measurements()
        followed = now["heartbeat_echo"] == value
    values = {"blocks": sizes, "heartbeat_echo": now["heartbeat_echo"], "scan_count": now["scan_count"]}
    if now["scan_count"] == start["scan_count"]:
        return _fail("PLC", address, "DB10–12 answer, but DB12's scan counter does not move",
                     "the PLC is in STOP or its program does not update DB12: switch it to RUN and check OB1",
                     **values)
    if not followed:
        return _fail("PLC", address, f"DB10–12 answer, but the heartbeat echo does not follow ({value} written, "
                     f"{now['heartbeat_echo']} echoed within {seconds:g} s)",
                     "the PLC program must copy DB10 heartbeat into DB12 heartbeat_echo every scan and run the "
                     "watchdog (the README of `rig-daq plc export`)", **values)
    blocks = ", ".join(f"{k} {v} B" for k, v in sizes.items())
    return Finding("PLC", True, address, f"{blocks} readable (PUT/GET allowed); heartbeat echo follows", "", values)


# -- load cell ---------------------------------------------------------------------------------
FLOAT32_TINY = float(np.finfo(np.float32).tiny)   # float32's smallest normal number


def _plausible(force_n: float, scale: float, limit_n: float) -> bool:
    """Within what the rig can carry, and not a value no scale sends: a non-zero float32 below the
    smallest normal one is what a round reading looks like with its words swapped (2000.0 kg reads
    2.5e-41). An unloaded cell's noise near zero (0.0067 N, say) is a reading like any other; a
    thousandth of a kilogram was the bound once, and failed the check of a working cell."""
    kg = force_n / scale
    return math.isfinite(force_n) and -0.1 * limit_n <= force_n <= 1.5 * limit_n and \
        (kg == 0 or abs(kg) >= FLOAT32_TINY)


def check_loadcell(config: RigConfig) -> Finding:
    cfg = config.loadcell
    address = f"{cfg.host}:{cfg.port} device {cfg.device_id} {cfg.register_type} register {cfg.register}"
    limit = config.limits.axle_force_n.high
    with LoadCell(cfg) as cell:
        sample = cell.read()
        raw = cell.read_registers() if sample.ok else None
    if not sample.ok:
        return _fail("load cell", address, sample.error or "no answer",
                     "check the WP231's IP address and that Modbus TCP is enabled on it; the register map is "
                     "[loadcell] in rig.toml")
    kg = sample.force_n / cfg.scale
    values = {"force_n": sample.force_n, "registers": raw}
    if _plausible(sample.force_n, cfg.scale, limit):
        return Finding("load cell", True, address, f"{sample.force_n:.0f} N ({kg:.1f} kg at {cfg.scale:g} N/kg)",
                       "", values)
    hint = ""
    if raw is not None and cfg.data_type == "float32":
        other = "little" if cfg.word_order == "big" else "big"
        swapped = decode_force_n(replace(cfg, word_order=other), raw)
        if _plausible(swapped, cfg.scale, limit):
            hint = f"; with word_order = \"{other}\" it reads {swapped:.0f} N: set that in [loadcell]"
    return _fail("load cell", address, f"implausible axle force {sample.force_n:.4g} N (the rig takes up to "
                 f"{limit:g} N)", "check the register address, data type and word order in [loadcell]" + hint,
                 **values)


# -- CAN thermocouple module ---------------------------------------------------------------------
def check_can(config: RigConfig, seconds: float = 3.0) -> Finding:
    cfg = config.can_thermocouples
    address = f"{cfg.interface}:{cfg.channel}" + (f" {cfg.options}" if cfg.options else "")
    try:
        layout = module_layout(cfg)
    except ValueError as exc:
        return _fail("CAN thermocouples", address, str(exc), "fix [can_thermocouples] dbc / frame_ids")
    try:
        bus = open_bus(cfg)
    except OSError as exc:
        return _fail("CAN thermocouples", address, str(exc),
                     "check the interface and channel in [can_thermocouples] and that the adapter is plugged in")
    counts: dict[int, int] = {}
    latest: dict[str, tuple[float, int, float]] = {}
    try:
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            msg = bus.recv(timeout=min(left, 0.5))
            if msg is None or msg.is_error_frame:
                continue
            counts[msg.arbitration_id] = counts.get(msg.arbitration_id, 0) + 1
            frame = layout.by_id.get(msg.arbitration_id)
            if frame is not None and len(msg.data) == 8:
                for connector, temp, status, cj in frame.decode(msg.data):
                    if frame.high_resolution or connector not in latest:
                        latest[connector] = (temp, status, cj)
    finally:
        bus.shutdown()
    rates = {f"0x{i:03X}": round(n / seconds, 1) for i, n in sorted(counts.items())}
    expected = {f"0x{f.frame_id:03X}": f.name for f in layout.frames.values()}
    values: dict[str, Any] = {"frames_per_s": rates, "expected_ids": expected}
    if not counts:
        return _fail("CAN thermocouples", address, f"no CAN frame in {seconds:g} s",
                     f"check the module's power and wiring, the 120 Ω termination and the bitrate ({cfg.bitrate})",
                     **values)
    ours = [i for i in counts if i in layout.by_id]
    if not ours:
        return _fail("CAN thermocouples", address, f"frames arrive ({', '.join(rates)}), none with the module's IDs "
                     f"({', '.join(expected)})", "set [can_thermocouples] frame_ids to the IDs configured on the "
                     "module (or use the DBC that came with it: dbc = \"…\")", **values)
    words, bad = [], []
    for name, connector in cfg.channels.items():
        reading = latest.get(connector)
        if reading is None:
            bad.append(f"{name} ({connector}): no reading")
            continue
        temp, status, cj = reading
        state = MODULE_STATUS.get(status)
        values[name] = {"connector": connector, "temperature_c": temp, "status": state.value if state else status}
        if not -20.0 <= cj <= 85.0:
            return _fail("CAN thermocouples", address, f"frames at the module's IDs decode to a cold junction of "
                         f"{cj:.1f} °C: not the CANmod.temp's layout", "use the DBC that came with the module "
                         "([can_thermocouples] dbc) and check frame_ids", **values)
        if state is not MODULE_STATUS[0]:
            bad.append(f"{name} ({connector}): {state.value.replace('_', ' ') if state else status}")
        else:
            words.append(f"{name} ({connector}) {temp:.1f} °C")
    cold = next(iter(latest.values()))[2]
    values["cold_junction_c"] = cold
    rate_text = ", ".join(f"{k} {v}/s" for k, v in rates.items())
    if bad:
        return _fail("CAN thermocouples", address, f"{rate_text}; " + "; ".join(bad),
                     "check the thermocouple plugs on the named connectors and [can_thermocouples] channels",
                     **values)
    foreign = [k for k in rates if int(k, 16) not in layout.by_id]
    extra = f"; other IDs on the bus: {', '.join(foreign)}" if foreign else ""
    return Finding("CAN thermocouples", True, address, f"{rate_text}; " + ", ".join(words) +
                   f"; cold junction {cold:.1f} °C{extra}", "", values)


def check_wheel(config: RigConfig, thermocouples: Finding) -> Finding | None:
    """Whether a test would start cold (the cold-start check, rig_daq.protocol.cold_start): every
    thermocouple within [protocol] start_within_c of the cold junction. None without readings."""
    values, within = thermocouples.values, config.protocol.start_within_c
    cold = values.get("cold_junction_c")
    temps = {name: v["temperature_c"] for name, v in values.items()
             if isinstance(v, dict) and "temperature_c" in v and v.get("status") == "ok"}
    if not thermocouples.ok or cold is None or not temps:
        return None
    hottest, above = hottest_above(temps, cold)
    found = {"hottest": hottest, "above_ambient_c": round(above, 2), "start_within_c": within}
    words = f"the {hottest} is {above:.1f} °C above ambient ({cold:.1f} °C)"
    if above > within:
        return _fail("wheel temperature", "thermocouples", f"{words}: more than {within:g} °C, a test would be "
                     "refused now", "let the wheel cool (rig-daq run says how long by the model), or start with "
                     "--allow-warm-start REASON", **found)
    return Finding("wheel temperature", True, "thermocouples", f"{words}: cold, within {within:g} °C", "", found)


def check_calibration(config: RigConfig, today: date) -> Finding | None:
    """Each instrument's calibration in [calibration]: a warning (not a failure) when one is due within
    warn_days or past it. None when rig.toml records none."""
    recorded = config.calibration.recorded()
    if not recorded:
        return None
    due = config.calibration.due(today)
    names = ", ".join(f"{name} {c['reference']} (due {c['due']})" for name, c in recorded.items())
    if due:
        return Finding("calibration", True, "[calibration]", "; ".join(due), "recalibrate, then update "
                       "[calibration] in rig.toml", {"due": due, "recorded": recorded}, warning=True)
    return Finding("calibration", True, "[calibration]", f"in date: {names}", "", {"recorded": recorded})


# -- NI-DAQmx ------------------------------------------------------------------------------------
def check_ni(config: RigConfig) -> Finding:
    cfg = config.ni_thermocouples
    address = ", ".join(f"{n} {c}" for n, c in cfg.channels.items())
    try:
        import nidaqmx
        import nidaqmx.system
    except ImportError:
        return _fail("NI-DAQmx thermocouples", address, "the Python package nidaqmx is not installed",
                     "pip install 'rig-daq[ni]' (and NI-DAQmx from ni.com on this PC)")
    try:
        devices = [d.name for d in nidaqmx.system.System.local().devices]
    except Exception as exc:   # nidaqmx raises DaqNotFoundError and friends without the driver
        return _fail("NI-DAQmx thermocouples", address, f"the NI-DAQmx driver is not usable ({exc})",
                     "install NI-DAQmx from ni.com and check the SCXI chassis in NI MAX")
    wanted = sorted({c.split("/")[0] for c in (*cfg.channels.values(), cfg.cold_junction_channel)})
    missing = [d for d in wanted if d not in devices]
    if missing:
        return _fail("NI-DAQmx thermocouples", address, f"device(s) {', '.join(missing)} not found "
                     f"(found: {', '.join(devices) or 'none'})", "check the names in NI MAX and [ni_thermocouples]")
    return Finding("NI-DAQmx thermocouples", True, address, f"devices {', '.join(wanted)} found")


# -- camera ----------------------------------------------------------------------------------------
def check_camera(config: RigConfig, out: Path | None = None) -> Finding:
    cam = config.camera
    folder = Path(cam.export_dir)
    address = str(folder / cam.pattern)
    if not folder.is_dir():
        return _fail("camera", address, f"{folder} does not exist", "create it, or point [camera] export_dir at the "
                     "folder FLIR Tools exports to")
    if not os.access(folder, os.R_OK | os.X_OK):
        return _fail("camera", address, f"{folder} is not readable by this user", "give the service's user read "
                     "access to it")
    exports = sorted((p for p in folder.glob(cam.pattern) if not p.name.startswith(".")),
                     key=lambda p: p.stat().st_mtime)
    if not exports:
        return _fail("camera", address, "no export in the folder", "start the camera's periodic export (FLIR Tools: "
                     f"every {cam.interval_s:g} s) into this folder")
    newest = exports[-1]
    age = time.time() - newest.stat().st_mtime
    values: dict[str, Any] = {"newest": str(newest), "age_s": round(age, 1), "exports": len(exports)}
    try:
        image = read_export(newest, cam.emissivity, cam.reflected_c)
    except CameraFileError as exc:
        return _fail("camera", address, f"the newest export does not parse: {exc}", "export radiometric JPEGs "
                     "(or CSV matrices) from FLIR Tools", **values)
    height, width = image.celsius.shape
    try:
        TyreGeometry.from_config(cam).check((height, width), newest.name)
    except ValueError as exc:
        return _fail("camera", address, str(exc), "fix [camera] line_l1 / region_a1 / region_a2 for this image size "
                     "(`rig-daq camera annotate` shows them)", **values)
    if out is not None:
        values["annotated"] = str(annotate(image.celsius, TyreGeometry.from_config(cam), out, title=newest.name))
    if age > 2 * cam.interval_s:
        return _fail("camera", address, f"the newest export, {newest.name}, is {age:.0f} s old", "the camera is "
                     f"not exporting now: start the periodic export (every {cam.interval_s:g} s)", **values)
    shown = f"; L1/A1/A2 drawn in {values['annotated']}" if "annotated" in values else ""
    return Finding("camera", True, address, f"{newest.name} ({width}×{height}) {age:.0f} s old parses; the geometry "
                   f"fits{shown}", "", values)


# -- data folder -------------------------------------------------------------------------------
def eight_hour_bytes(config: RigConfig, image_bytes: int) -> float:
    """What an 8 h test writes: each CSV's rows at its rate × a typical row (both from the run folder's
    schema), and one image per interval."""
    per_second = sum(f.row_chars() * (f.rows_per_s or 0.0) for f in FILES.values())
    per_second += FILES["thermal.csv"].row_chars() / config.camera.interval_s
    return TEST_HOURS * 3600 * (per_second + image_bytes / config.camera.interval_s)


def check_data_folder(config: RigConfig, data_dir: Path) -> Finding:
    address = str(data_dir)
    probe = data_dir if data_dir.exists() else next((p for p in data_dir.parents if p.exists()), Path("."))
    if data_dir.exists() and not os.access(data_dir, os.W_OK):
        return _fail("data folder", address, "not writable by this user", "give the service's user write access")
    free = shutil.disk_usage(probe).free
    exports = sorted(Path(config.camera.export_dir).glob(config.camera.pattern)) if Path(
        config.camera.export_dir).is_dir() else []
    image = exports[-1].stat().st_size if exports else 0
    need = eight_hour_bytes(config, image)
    values = {"free_mb": round(free / 1e6, 1), "test_mb": round(need / 1e6, 1)}
    tests = free / need
    if tests < 1.5:
        return _fail("data folder", address, f"{free / 1e6:.0f} MB free; an 8 h test writes about {need / 1e6:.0f} MB",
                     "free space or point [service] data_dir / --out at a bigger disk", **values)
    return Finding("data folder", True, address, f"{free / 1e9:.1f} GB free: room for {tests:.0f} tests of 8 h "
                   f"(about {need / 1e6:.0f} MB each)", "", values)


def commission(config: RigConfig, data_dir: Path, seconds: float = 3.0, annotated: Path | None = None) -> list[Finding]:
    """Every configured device, in the order a technician walks the rig."""
    findings = [check_plc(config, seconds), check_loadcell(config)]
    thermocouples = check_ni(config) if config.protocol.thermocouple_source == "ni" else check_can(config, seconds)
    findings.append(thermocouples)
    wheel = check_wheel(config, thermocouples)
    if wheel is not None:
        findings.append(wheel)
    findings += [check_camera(config, annotated), check_data_folder(config, data_dir)]
    calibration = check_calibration(config, datetime.now(UTC).date())
    if calibration is not None:
        findings.append(calibration)
    return findings

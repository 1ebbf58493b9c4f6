"""Run folders straight from a plant and its sensors, without the wires or the PLC's protocol.

`python -m plc_sim synth --plant physical --wheel dual-steel --power 2500 --out DIR` writes one run
folder of rig_daq's schema (source ``synthetic``, the plant named in run.json) in seconds per 8 h
test: for users' studies and for the analysis tests. The rows come every ``step_s`` (coarser than a
real run's), the braking power drifts up as in spec §2, and the sensors are the simulator's own
(beam at the hot end, offsets within ±2.2 °C, noise; camera L1/A1/A2). The files are written by
rig_daq.runfolder itself, so the format a synthetic run has cannot drift from a real run's.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import numpy as np

from rig_daq.config import PROTOCOL_BRAKE_LIMIT_C, PROTOCOL_TYRE_LIMIT_C, RIG_MAX_BRAKING_POWER_W
from rig_daq.runfolder import COLUMNS, RunFolder
from rig_daq.schema import RunMeta
from rig_daq.thermal import DEFAULT_AMBIENT_C, all_wheels, wheel_spec

from .plant import PLANTS, Plant, PlantInputs, check_ambient, check_seed, constants, reference_wheels
from .sensors import THERMOCOUPLES, Thermocouples

PLC_COLUMNS = COLUMNS["plc.csv"][2:]


def drift_ratio(wheel: str) -> float:
    """spec §2: braking power at 4 h over its start value (references' mean for derived wheels)."""
    drifts = [wheel_spec(w).braking_power_w for w in reference_wheels(wheel)]
    ratios = [d["at_4h"] / d["start"] for d in drifts]
    return float(np.mean(ratios))


def synthesize_run(data_dir: str | Path, wheel: str, braking_power_w: float, *, free_roll_h: float = 1.0,
                   braking_h: float = 4.0, seed: int = 0, ambient_c: float = DEFAULT_AMBIENT_C, step_s: float = 10.0,
                   camera_noise_c: float = 0.1, rig: str = "synth", run_id: str | None = None,
                   plant: str = "lumped", nominal: bool = False) -> Path:
    """One run folder in ``data_dir``; ``plant`` names the thermal physics (plc_sim.plant.PLANTS),
    ``seed`` the sensors' noise and the physical plant's lab, ``nominal`` that lab without drift or
    variation. Returns the folder's path."""
    if plant not in PLANTS:
        raise ValueError(f"unknown plant {plant!r}; choose from {', '.join(PLANTS)}")
    if nominal and plant != "physical":
        raise ValueError("nominal: the lab without drift is the physical plant's; use it with plant physical")
    rng = np.random.default_rng(seed)
    c = constants()
    truth = Plant(wheel, ambient_c=ambient_c, plant=plant, seed=seed, nominal=nominal)
    truth.cylinder_m = c["rated"]["axle_force_n"] / c["hydraulics"]["stiffness_n_per_m"]
    truth.speed_kmh = c["rated"]["speed_kmh"]
    inputs = PlantInputs(drive_on=True, speed_setpoint_kmh=truth.speed_kmh)
    sensors = Thermocouples(rng)
    run_id = run_id or f"synthetic-{wheel}-{braking_power_w:g}W-{seed}"
    folder = RunFolder.create(data_dir, RunMeta(
        id=run_id, source="synthetic", rig=rig, wheel=wheel, operator="synthetic", clock="synthetic",
        ambient_c=ambient_c, plant=plant,
        simulator={"plant": plant, "seed": seed, "nominal": nominal, "step_s": step_s},
        setpoints={"braking_power_w": braking_power_w}, durations_h={"free_roll": free_roll_h, "braking": braking_h},
        limits={"brake_c": PROTOCOL_BRAKE_LIMIT_C, "tyre_c": PROTOCOL_TYRE_LIMIT_C, "raised": False, "override": None}))
    ratio = drift_ratio(wheel)
    t, total = 0.0, (free_roll_h + braking_h) * 3600
    next_image = 0.0
    while t <= total + 1e-9:
        braking = t >= free_roll_h * 3600
        into = t - free_roll_h * 3600
        power = braking_power_w * (1 + (ratio - 1) * into / (4 * 3600)) if braking else 0.0
        phase = "braking" if braking else "free-roll"
        reading = sensors.read_c(truth)
        folder.row("thermocouples.csv", t, {**{f"{n}_c": reading[n] for n in THERMOCOUPLES},
                                            **{f"{n}_status": "ok" for n in THERMOCOUPLES},
                                            "cold_junction_c": truth.ambient_c})
        values = {"phase": phase, "speed_kmh": truth.speed_kmh, "driving_power_w": truth.free_roll_power_w() + power,
                  "braking_power_w": power if braking else None, "axle_force_n": truth.axle_force_n,
                  "drive_running": True, "load_active": True, "brake_loop_active": braking}
        folder.row("plc.csv", t, {name: values.get(name, 0) for name in PLC_COLUMNS})
        if t >= next_image - 1e-9:
            noise = rng.standard_normal(3) * camera_noise_c
            folder.row("thermal.csv", t, {"file": "", "tyre_avg_c": truth.temperature("tyre") + noise[0],
                                          "tyre_max_c": truth.max_tyre_c + noise[1],
                                          "rim_c": truth.temperature("rim") + noise[2]})
            next_image += 30.0
        truth.brake_override_w = power
        truth.step(step_s, inputs)
        t += step_s
    folder.event(t, "phase", "done")
    folder.finish("completed")
    return folder.path


def main(argv: list[str] | None = None) -> int:
    """`python -m plc_sim synth …`: one run folder from a plant alone."""
    p = argparse.ArgumentParser(prog="python -m plc_sim synth",
                                description="a run folder from a plant and its sensors alone (no wires, no PLC)")
    p.add_argument("--plant", choices=PLANTS, default="lumped",
                   help="the thermal physics: lumped (the model itself, default) or physical")
    p.add_argument("--wheel", choices=all_wheels(), required=True)
    p.add_argument("--power", type=float, required=True, metavar="W", help="braking power at the start of braking")
    p.add_argument("--seed", type=int, default=0, help="the sensors' noise and the physical plant's lab (default 0)")
    p.add_argument("--nominal", action="store_true", help="the physical plant's lab without drift or variation")
    p.add_argument("--free-roll-h", type=float, default=4.0, metavar="H", help="default 4 (spec §2)")
    p.add_argument("--braking-h", type=float, default=4.0, metavar="H", help="default 4 (spec §2)")
    p.add_argument("--ambient", type=float, default=DEFAULT_AMBIENT_C, metavar="C")
    p.add_argument("--step-s", type=float, default=10.0, metavar="S", help="seconds between rows (default 10)")
    p.add_argument("--id", metavar="NAME", help="the run's name (default synthetic-WHEEL-PLANT-POWERW-SEED)")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="data folder; the run gets a folder in it")
    args = p.parse_args(argv)
    if not 0 < args.power <= RIG_MAX_BRAKING_POWER_W:
        p.error(f"--power must be in (0, {RIG_MAX_BRAKING_POWER_W:g}] W, got {args.power:g}")
    for name in ("free_roll_h", "braking_h"):
        if not 0 <= getattr(args, name) <= 24:
            p.error(f"--{name.replace('_', '-')} must be within 0–24 h, got {getattr(args, name):g}")
    if args.braking_h <= 0:
        p.error("--braking-h must be > 0")
    if not 1 <= args.step_s <= 60:
        p.error(f"--step-s must be within 1–60 s, got {args.step_s:g}")
    if args.nominal and args.plant != "physical":
        p.error("--nominal: use it with --plant physical")
    for name, check in (("ambient", check_ambient), ("seed", check_seed)):
        try:
            check(getattr(args, name))
        except ValueError as exc:
            p.error(f"--{name}: {exc}")
    run_id = args.id or f"synthetic-{args.wheel}-{args.plant}-{args.power:g}W-{args.seed}"
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}", run_id):
        p.error(f"--id must be a plain name (letters, digits, . _ -, not starting with a dot), got {run_id!r}")
    if args.out.exists() and not args.out.is_dir():
        p.error(f"--out {args.out}: not a folder")
    if (args.out / run_id).exists():
        print(f"plc_sim synth: error: {args.out / run_id} exists; nothing written (choose --id or --out)",
              file=sys.stderr)
        return 1
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"plc_sim synth: error: --out {args.out}: {exc.strerror or exc}; nothing written", file=sys.stderr)
        return 1
    path = synthesize_run(args.out, args.wheel, args.power, free_roll_h=args.free_roll_h, braking_h=args.braking_h,
                          seed=args.seed, ambient_c=args.ambient, step_s=args.step_s, run_id=run_id,
                          plant=args.plant, nominal=args.nominal)
    print(f"plc_sim synth: {args.wheel} on the {args.plant} plant at {args.power:g} W: {path}")
    return 0

"""Run folders straight from the plant and its sensors, without the wires or the protocol.

For the analysis tests: sixteen 4 h braking runs in seconds instead of sixteen minutes. The
files have the run-folder format of rig_daq.runfolder (coarser rows: every `step_s`), the
braking power drifts up as in spec §2, and the sensors are the simulator's own (beam at the hot
end, offsets within ±2.2 °C, noise; camera L1/A1/A2).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from plc_sim.plant import Plant, PlantInputs, constants, reference_wheels
from plc_sim.sensors import THERMOCOUPLES, Thermocouples
from rig_daq.config import PROTOCOL_BRAKE_LIMIT_C, PROTOCOL_TYRE_LIMIT_C
from rig_daq.runfolder import COLUMNS, RunFolder
from rig_daq.schema import RunMeta
from rig_daq.thermal import DEFAULT_AMBIENT_C, wheel_spec

PLC_COLUMNS = COLUMNS["plc.csv"][2:]


def drift_ratio(wheel: str) -> float:
    """spec §2: braking power at 4 h over its start value (references' mean for derived wheels)."""
    drifts = [wheel_spec(w).braking_power_w for w in reference_wheels(wheel)]
    ratios = [d["at_4h"] / d["start"] for d in drifts]
    return float(np.mean(ratios))


def synthesize_run(data_dir: str | Path, wheel: str, braking_power_w: float, *, free_roll_h: float = 1.0,
                   braking_h: float = 4.0, seed: int = 0, ambient_c: float = DEFAULT_AMBIENT_C, step_s: float = 10.0,
                   camera_noise_c: float = 0.1, rig: str = "synth", run_id: str | None = None) -> Path:
    rng = np.random.default_rng(seed)
    c = constants()
    plant = Plant(wheel, ambient_c=ambient_c)
    plant.cylinder_m = c["rated"]["axle_force_n"] / c["hydraulics"]["stiffness_n_per_m"]
    plant.speed_kmh = c["rated"]["speed_kmh"]
    inputs = PlantInputs(drive_on=True, speed_setpoint_kmh=plant.speed_kmh)
    sensors = Thermocouples(rng)
    run_id = run_id or f"synthetic-{wheel}-{braking_power_w:g}W-{seed}"
    folder = RunFolder.create(data_dir, RunMeta(
        id=run_id, source="synthetic", rig=rig, wheel=wheel, operator="synthetic", clock="synthetic",
        ambient_c=ambient_c,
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
        reading = sensors.read_c(plant)
        folder.row("thermocouples.csv", t, {**{f"{n}_c": reading[n] for n in THERMOCOUPLES},
                                            **{f"{n}_status": "ok" for n in THERMOCOUPLES},
                                            "cold_junction_c": ambient_c})
        values = {"phase": phase, "speed_kmh": plant.speed_kmh, "driving_power_w": plant.free_roll_power_w() + power,
                  "braking_power_w": power if braking else None, "axle_force_n": plant.axle_force_n,
                  "drive_running": True, "load_active": True, "brake_loop_active": braking}
        folder.row("plc.csv", t, {name: values.get(name, 0) for name in PLC_COLUMNS})
        if t >= next_image - 1e-9:
            noise = rng.standard_normal(3) * camera_noise_c
            folder.row("thermal.csv", t, {"file": "", "tyre_avg_c": plant.temperature("tyre") + noise[0],
                                          "tyre_max_c": plant.max_tyre_c + noise[1],
                                          "rim_c": plant.temperature("rim") + noise[2]})
            next_image += 30.0
        plant.brake_override_w = power
        plant.step(step_s, inputs)
        t += step_s
    folder.event(t, "phase", "done")
    folder.finish("completed")
    return folder.path

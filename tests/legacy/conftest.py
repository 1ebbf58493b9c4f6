"""Tests made with `rig-daq run --sim` (half an hour of free roll, half an hour of braking), the map
that fits its camera, and helpers to run `rig-daq import`."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from drivers.config import CameraConfig
from plc_sim.harness import SERVICE_SIM_DEFAULTS
from plc_sim.rig import scaled_camera
from tests.conftest import made_once

WHEELS = ("dual-steel", "single-steel")
POWER_W = 2500
FREE_ROLL_H = BRAKING_H = 0.5
BRAKING_ROWS = int(0.9 * BRAKING_H * 3600)   # 1 Hz PLC rows with a braking power, at the least




@pytest.fixture(scope="session")
def sim_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One simulated test per wheel: {wheel: run folder}, made once for every worker (read only)."""
    with made_once(tmp_path_factory, "legacy-original") as (data, to_make):
        # the wheels' tests side by side (each in a data folder of its own): one test's wall time, not two
        running = [subprocess.Popen([sys.executable, "-m", "rig_daq", "run", "--sim", "--wheel", wheel, "--power",
                                     str(POWER_W), "--out", str(data / wheel), "--free-roll-h", str(FREE_ROLL_H),
                                     "--braking-h", str(BRAKING_H), "--json", "--quiet"],
                                    stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
                   for wheel in (WHEELS if to_make else ())]
        for proc in running:
            _, err = proc.communicate(timeout=600)
            assert proc.returncode == 0, err
    return {wheel: next(p for p in (data / wheel).iterdir() if (p / "run.json").is_file()) for wheel in WHEELS}


@pytest.fixture(scope="session")
def sim_map(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """legacy.toml with the L1 / A1 / A2 geometry of the simulator's camera (scaled from the T640's)."""
    cam = scaled_camera(CameraConfig(), *SERVICE_SIM_DEFAULTS["camera_size"])
    path = tmp_path_factory.mktemp("map") / "legacy.toml"
    path.write_text(f"[camera]\nline_l1 = {[list(p) for p in cam.line_l1]}\nregion_a1 = {list(cam.region_a1)}\n"
                    f"region_a2 = {list(cam.region_a2)}\n")
    return path


def import_args(files: dict, wheel: str, sim_map: Path, out: Path, *extra: object) -> list[object]:
    return ["import", "--wheel", wheel, "--braking-power", POWER_W, "--plc", files["plc"],
            "--thermocouples", files["thermocouples"], "--camera", files["camera"], "--map", sim_map,
            "--ambient", 25, "--out", out, *extra]

"""Imports with the thermocouples in plain CSV files (two of them, joined), and with sources missing."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rig_testdata.legacy_export import TC_CHANNELS, export_run
from tests.conftest import run_main

from .conftest import BRAKING_ROWS, POWER_W


def _csv_logs(run: Path, folder: Path, offset_s: float, overlap: bool = False) -> list[Path]:
    """The thermocouple log as two plain CSV files (ISO times with ms on the PC's clock)."""
    tcs = pd.read_csv(run / "thermocouples.csv")
    clock = pd.to_datetime(tcs["utc"]).dt.tz_localize(None) + pd.Timedelta(seconds=offset_s)
    frame = pd.DataFrame({"Time": clock.dt.strftime("%Y-%m-%d %H:%M:%S.%f"),
                          **{column: tcs[f"{name}_c"] for name, column in TC_CHANNELS.items()}})
    half = len(frame) // 2
    parts = (frame.iloc[:half + (100 if overlap else 0)], frame.iloc[half:])
    paths = []
    for n, part in enumerate(parts, start=1):
        paths.append(folder / f"tc_part{n}.csv")
        part.to_csv(paths[-1], index=False)
    return paths[::-1]   # given out of order: the import sorts them by time


def test_two_csv_logs_are_joined(sim_runs: dict, sim_map: Path, tmp_path: Path) -> None:
    run = sim_runs["dual-steel"]
    files = export_run(run, tmp_path / "legacy", {"camera": 7.0})
    logs = _csv_logs(run, tmp_path, -3.0)
    done = run_main("import", "--wheel", "dual-steel", "--braking-power", POWER_W, "--plc", files["plc"],
                   "--thermocouples", *logs, "--camera", files["camera"], "--map", sim_map, "--out", tmp_path / "out",
                   "--json")
    assert done.returncode == 0, done.stderr
    meta = json.loads(done.stdout)
    assert meta["imported"]["offsets"]["thermocouples"]["used_s"] == pytest.approx(-3.0 - files["plc_shift_s"],
                                                                                   abs=1.0)
    original = pd.read_csv(run / "thermocouples.csv")
    imported = pd.read_csv(tmp_path / "out" / meta["id"] / "thermocouples.csv")
    np.testing.assert_allclose(imported["shoe_c"], original["shoe_c"], atol=1e-4)
    assert [o["path"] for o in meta["imported"]["originals"] if o["kind"] == "thermocouples"] == \
        [str(p.resolve()) for p in logs[::-1]]
    # ambient from the thermocouples' first minute when not given
    assert meta["ambient_from"] == "the thermocouples' first minute"
    assert meta["ambient_c"] == pytest.approx(original[original["t_s"] < 61][["beam_c", "shoe_c", "bolt_c"]]
                                              .mean().mean(), abs=0.01)


def test_overlapping_logs_are_refused(sim_runs: dict, sim_map: Path, tmp_path: Path) -> None:
    run = sim_runs["dual-steel"]
    files = export_run(run, tmp_path / "legacy", {})
    logs = _csv_logs(run, tmp_path, 0.0, overlap=True)
    done = run_main("import", "--wheel", "dual-steel", "--braking-power", POWER_W, "--plc", files["plc"],
                   "--thermocouples", *logs, "--map", sim_map, "--out", tmp_path / "out")
    assert done.returncode == 2
    assert "tc_part2.csv: overlaps tc_part1.csv" in done.stderr
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_plc_log_alone_imports_with_a_warning(sim_runs: dict, sim_map: Path, tmp_path: Path) -> None:
    files = export_run(sim_runs["dual-steel"], tmp_path / "legacy", {})
    done = run_main("import", "--wheel", "dual-steel", "--braking-power", POWER_W, "--plc", files["plc"],
                   "--out", tmp_path / "out")
    assert done.returncode == 0, done.stderr
    assert "warning: no thermocouples given" in done.stdout and "warning: no camera given" in done.stdout
    folder = next((tmp_path / "out").iterdir())
    plc = pd.read_csv(folder / "plc.csv")
    # losses held at the free-roll mean without a tyre reading
    assert plc["braking_power_w"].notna().sum() > BRAKING_ROWS
    analysis = run_main("analyze", folder, folder, "--out", tmp_path / "fit")
    assert analysis.returncode == 2 and "beam_c" in analysis.stderr


def test_a_log_that_also_holds_another_days_segment_is_refused_before_any_alignment():
    """A thermocouple log whose segments span 2001 and the test's day (its first segment's date
    wrong) lies partly over the PLC log; aligning over 25 years of seconds would take the machine's
    memory, so the overlap check refuses it, naming the file, before anything is aligned."""
    from pathlib import Path

    import numpy as np

    from rig_daq.legacy.importer import _check_overlap
    from rig_daq.legacy.sources import LegacyFileError, Source

    day = 1_797_000_000.0                      # a day in 2026, as seconds since 1970
    plc = Source("plc", [Path("plc_gui.csv")], day + np.arange(0.0, 7200.0), {})
    both = Source("thermocouples", [Path("thermocouples.lvm")],
                  np.concatenate([978_307_200.0 + np.arange(0.0, 600.0), day + np.arange(600.0, 7200.0)]), {})
    with pytest.raises(LegacyFileError, match="thermocouples.lvm.*do not overlap the PLC log.*--offset"):
        _check_overlap(both, 0.0, plc)
    _check_overlap(Source("thermocouples", [Path("ok.lvm")], day + 3.0 + np.arange(0.0, 7200.0), {}), 0.0, plc)

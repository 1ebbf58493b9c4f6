"""Helpers for the store's tests: the CLI, short simulated tests, synthetic runs settled."""

from __future__ import annotations

from pathlib import Path

import pytest

from rig_daq.store import settle
from rig_testdata.synth import synthesize_run

ROOT = Path(__file__).resolve().parents[2]




def synthetic(data: Path, n: int, rig: str, store: Path | None = None, hours: float = 0.5) -> list[Path]:
    """``n`` synthetic runs of ``rig`` (a few hundred rows each), settled (twins, and published to ``store``)."""
    wheels = ("dual-steel", "dual-aluminium", "single-steel", "single-aluminium")
    folders = []
    for i in range(n):
        folder = synthesize_run(data, wheels[i % 4], 1000 + 1000 * (i % 4), seed=i, rig=rig, free_roll_h=0.2,
                                braking_h=hours, step_s=30.0, run_id=f"synthetic-{rig}-{i:03d}")
        assert settle(folder, store) is None
        folders.append(folder)
    return folders


@pytest.fixture
def store(tmp_path: Path) -> Path:
    path = tmp_path / "store"
    path.mkdir()
    return path

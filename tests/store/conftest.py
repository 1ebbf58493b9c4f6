"""Helpers for the store's tests: the CLI, short simulated tests, synthetic runs settled."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rig_daq.store import settle
from rig_testdata.synth import synthesize_run
from tests.conftest import rig_daq

ROOT = Path(__file__).resolve().parents[2]




def sim_run(out: Path, rig: str, *extra: object, wheel: str = "single-aluminium", power: int = 4000,
            braking_h: float = 0.03) -> Path:
    """A short `rig-daq run --sim` test (about ten seconds); its run folder."""
    done = rig_daq("run", "--sim", "--wheel", wheel, "--power", power, "--out", out, "--free-roll-h", 0.02,
                   "--braking-h", braking_h, "--rig", rig, "--json", "--quiet", *extra)
    assert done.returncode in (0, 3), done.stderr
    return out / json.loads(done.stdout)["id"]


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

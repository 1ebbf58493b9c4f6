"""Braking-power profiles."""

import numpy as np
import pytest

from rig_daq.thermal import profiles

T = np.arange(0, 7200 + 1, 60.0)


def test_linear_drift_spans_the_grid_or_a_duration():
    p = profiles.linear_drift(T, 2506.0, 2703.0)
    assert p[0] == 2506.0 and p[-1] == pytest.approx(2703.0)
    assert np.all(np.diff(p) > 0)
    half = profiles.linear_drift(T, 0.0, 100.0, duration_s=3600.0)
    assert half[T == 3600.0][0] == pytest.approx(100.0)


def test_steps_hold_each_level_from_its_time():
    p = profiles.steps(T, [(3600.0, 4000.0), (600.0, 1000.0)], initial_w=0.0)
    assert p[T < 600].max() == 0.0
    assert set(p[(T >= 600) & (T < 3600)]) == {1000.0}
    assert set(p[T >= 3600]) == {4000.0}


def test_on_off_cycles():
    p = profiles.on_off(T, 3000.0, on_s=600.0, off_s=300.0)
    assert p[T == 0][0] == 3000.0 and p[T == 540][0] == 3000.0
    assert p[T == 600][0] == 0.0 and p[T == 840][0] == 0.0 and p[T == 900][0] == 3000.0
    assert p.mean() == pytest.approx(3000.0 * 2 / 3, rel=0.02)
    with pytest.raises(ValueError):
        profiles.on_off(T, 1.0, on_s=0.0, off_s=1.0)

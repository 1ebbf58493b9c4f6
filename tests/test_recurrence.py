"""thermal.recurrence: the closed-form first-order recurrence against the recurrence written out."""

import numpy as np
import pytest

from rig_daq.thermal.recurrence import MAX_DECAY, first_order


def written_out(rate, drive, z0):
    z = [np.asarray(z0, dtype=float)]
    for k in range(drive.shape[0]):
        z.append(np.exp(-(rate if np.ndim(rate) < drive.ndim else rate[k])) * z[-1] + drive[k])
    return np.array(z)


@pytest.mark.parametrize("steps, scale", [(50, 1e-3), (3000, 0.4), (400, 40.0)])
def test_every_window_and_a_rate_for_every_step_or_one_row(steps, scale):
    """Short (one window), long (the decay passes MAX_DECAY several times: 3000 × 0.4 e-folds) and
    stiff (steps of up to 40 e-folds each); modes in columns, a rate per step or one for all."""
    rng = np.random.default_rng(3)
    rate = rng.uniform(0.0, scale, (steps, 3))
    drive = rng.normal(0.0, 5.0, (steps, 3))
    z0 = np.array([1.0, -2.0, 30.0])
    for r in (rate, rate[0]):
        expected = written_out(r, drive, z0)
        np.testing.assert_allclose(first_order(r, drive, z0), expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())


def test_a_step_past_the_windows_reach_and_no_steps():
    """One step decaying by more than exp(MAX_DECAY) can carry is taken as written; an empty
    recurrence is its start."""
    rate = np.array([1.0, 2 * MAX_DECAY, 0.5])
    drive = np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(first_order(rate, drive, 4.0), written_out(rate, drive, 4.0), rtol=1e-12)
    assert first_order(np.array([]), np.array([]), 5.0).tolist() == [5.0]

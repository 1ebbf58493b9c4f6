"""Maximum tyre temperature: the second-order model of spec §5, every case of time constants."""

import numpy as np
import pytest

from rig_daq.thermal import max_tyre_model, profiles
from rig_daq.thermal import tested_wheels as wheels_with_a_fit
from rig_daq.thermal.max_tyre import MaxTyreModel

T = np.arange(0, 8 * 3600 + 1, 30.0)


@pytest.mark.parametrize("name", wheels_with_a_fit())
def test_profile_simulation_matches_closed_form_step(name):
    model = max_tyre_model(name)
    closed = model.step_rise_c(T, 2500.0)
    simulated = model.rise_c(T, 2500.0)
    np.testing.assert_allclose(simulated, closed, atol=1e-9)
    # Non-uniform grid: same values at the shared times.
    grid = np.unique(np.concatenate([T[::7], [1.0, 17.0, 333.3]]))
    np.testing.assert_allclose(model.rise_c(grid, 2500.0), model.step_rise_c(grid, 2500.0), atol=1e-9)


@pytest.mark.parametrize("name", wheels_with_a_fit())
def test_step_starts_flat_and_ends_at_p_over_k(name):
    model = max_tyre_model(name)
    rise = model.step_rise_c(np.array([0.0, 1.0, 1e6]), 3000.0)
    assert rise[0] == pytest.approx(0.0, abs=1e-12)
    assert rise[1] < 1e-3  # second order: zero initial slope
    assert rise[2] == pytest.approx(3000.0 / model.K_w_per_c, rel=1e-9)


def test_critically_damped_case_is_the_limit_of_distinct_time_constants():
    critical = MaxTyreModel(3297.0, 3297.0, 78.49)
    for gap in (1e-3, 1e-5, 1e-7):
        near = MaxTyreModel(3297.0 * (1 + gap), 3297.0, 78.49)
        np.testing.assert_allclose(near.step_rise_c(T, 2500.0), critical.step_rise_c(T, 2500.0),
                                   atol=max(50 * gap, 1e-9))
    assert np.all(np.isfinite(critical.step_rise_c(T, 2500.0)))


def test_symmetric_in_the_two_time_constants():
    a = MaxTyreModel(5140.0, 211.9, 43.86).step_rise_c(T, 2500.0)
    b = MaxTyreModel(211.9, 5140.0, 43.86).step_rise_c(T, 2500.0)
    np.testing.assert_allclose(a, b, atol=1e-9)


def test_superposition_of_steps_for_a_profile():
    model = max_tyre_model("single-steel")
    power = profiles.steps(T, [(0.0, 2000.0), (7200.0, 500.0), (14400.0, 3000.0)])
    expected = (model.step_rise_c(T, 2000.0)
                + np.where(T >= 7200, model.step_rise_c(np.clip(T - 7200, 0, None), -1500.0), 0.0)
                + np.where(T >= 14400, model.step_rise_c(np.clip(T - 14400, 0, None), 2500.0), 0.0))
    np.testing.assert_allclose(model.rise_c(T, power), expected, atol=1e-9)


def test_absolute_temperature_adds_initial():
    model = max_tyre_model("dual-aluminium")
    series = model.simulate(T, 2500.0, initial_c=41.5)
    assert series.iloc[0] == pytest.approx(41.5)
    assert series.name == "tyre_max_c" and series.index.name == "t_s"


def test_no_fit_for_derived_wheels_and_bad_constants():
    with pytest.raises(ValueError, match="tested wheels"):
        max_tyre_model("dual-cfrp")
    with pytest.raises(ValueError, match="> 0"):
        MaxTyreModel(0.0, 10.0, 1.0)


def _per_step_reference(model, t, power):
    """The state space of spec §5 stepped by its matrix exponential (scipy.linalg), one step at a time."""
    from scipy.linalg import expm

    t1, t2, k = model.tau1_s, model.tau2_s, model.K_w_per_c
    block = np.zeros((3, 3))
    block[:2, :2] = [[-1.0 / t1, 0.0], [1.0 / t2, -1.0 / t2]]
    block[0, 2] = 1.0 / (k * t1)
    x, out = np.zeros(2), np.zeros(t.size)
    for i, dt in enumerate(np.diff(t)):
        m = expm(block * dt)
        x = m[:2, :2] @ x + m[:2, 2] * power[i]
        out[i + 1] = x[1]
    return out


@pytest.mark.parametrize("taus", [(5140.0, 211.9), (211.9, 5140.0), (3297.0, 3297.0), (3297.0 * (1 + 1e-8), 3297.0),
                                  (10.0, 50000.0)])
def test_a_profile_on_any_grid_is_the_state_space_stepped_exactly(taus):
    """rise_c against the matrix exponential of each step: uniform and uneven grids, distinct,
    equal and all but equal time constants (the fit's starts and bounds)."""
    rng = np.random.default_rng(7)
    model = MaxTyreModel(*taus, 43.86)
    for t in (np.arange(0.0, 4 * 3600 + 1, 30.0), np.cumsum(rng.uniform(0.5, 90.0, 400))):
        power = rng.uniform(0.0, 4000.0, t.size)
        reference = _per_step_reference(model, t, power)
        np.testing.assert_allclose(model.rise_c(t, power), reference, rtol=1e-11, atol=1e-11 * reference.max())

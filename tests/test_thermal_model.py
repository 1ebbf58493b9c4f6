"""Physics of the lumped model: balances, linearity, exactness against an ODE solver."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rig_daq.cli.model import limits_c
from rig_daq.thermal import all_wheels, profiles, wheel_model

HOUR = 3600.0


def test_matrices_follow_spec_layout():
    m = wheel_model("dual-steel")
    p = m.parameters
    assert m.states == ("beam", "shoe", "rim", "tyre")
    expected = np.array([
        [p.U_ba + p.U_sb, -p.U_sb, 0, 0],
        [-p.U_sb, p.U_sb + p.U_sr + p.U_sa, -p.U_sr, 0],
        [0, -p.U_sr, p.U_sr + p.U_ra + p.U_rt, -p.U_rt],
        [0, 0, -p.U_rt, p.U_rt + p.U_ta],
    ])
    np.testing.assert_array_equal(m.A, expected)
    np.testing.assert_array_equal(np.diag(m.B), [p.C_b, p.C_s, p.C_r, p.C_t])


@pytest.mark.parametrize("name", all_wheels())
@pytest.mark.parametrize("dof", [4, 5])
def test_steady_state_energy_balance(name, dof):
    m = wheel_model(name, dof=dof)
    p = m.parameters
    power = 2500.0
    ss = m.steady_state(power, ambient_c=18.0)
    to_air = sum(v for k, v in ss["heat_flow_w"].items() if k.endswith("_air"))
    assert to_air == pytest.approx(power + p.Q_friction + p.Q_hysteresis, rel=1e-12)
    # Each body's balance: what flows in equals what flows out.
    flows = ss["heat_flow_w"]
    net = dict.fromkeys(m.states, 0.0)
    net[m.states[int(np.argmax(m.braking_input))]] += power
    net["beam"] += p.Q_friction
    net["tyre"] += p.Q_hysteresis
    for key, q in flows.items():
        hot, cold = key.split("_")
        net[hot] -= q
        if cold != "air":
            net[cold] += q
    assert max(abs(v) for v in net.values()) < 1e-9


def test_seven_heat_flows_named_as_documented():
    ss = wheel_model("single-steel").steady_state(1000.0)
    assert list(ss["heat_flow_w"]) == ["shoe_beam", "shoe_rim", "rim_tyre", "beam_air", "shoe_air",
                                       "rim_air", "tyre_air"]
    assert list(ss["temperature_c"]) == ["beam", "shoe", "rim", "tyre"]
    assert all(q > 0 for q in ss["heat_flow_w"].values())  # heat flows away from the brake


def test_long_simulation_settles_on_steady_state():
    m = wheel_model("dual-aluminium")
    t = np.linspace(0, 60 * HOUR, 721)
    df = m.simulate(t, 3000.0, initial_c=[20, 20, 20, 20], ambient_c=20.0)
    ss = m.steady_state(3000.0, ambient_c=20.0)["temperature_c"]
    np.testing.assert_allclose(df.iloc[-1].to_numpy(), list(ss.values()), atol=1e-6)


def test_default_initial_is_free_roll_steady_state():
    m = wheel_model("dual-steel")
    df = m.simulate(np.arange(0, 601, 30.0), 0.0)
    free_roll = list(m.steady_state(0.0)["temperature_c"].values())
    np.testing.assert_allclose(df.to_numpy(), np.tile(free_roll, (len(df), 1)), atol=1e-9)
    assert list(df.columns) == ["beam_c", "shoe_c", "rim_c", "tyre_c"]
    assert df.index.name == "t_s"


def test_superposition():
    """Linear system: the rise over free roll from two inputs is the sum of the rises."""
    m = wheel_model("single-aluminium")
    t = np.arange(0, 4 * HOUR + 1, 30.0)
    p1 = profiles.on_off(t, 2000.0, on_s=1800, off_s=900)
    p2 = profiles.linear_drift(t, 500.0, 1500.0)
    base = m.simulate(t, 0.0).to_numpy()
    r1 = m.simulate(t, p1).to_numpy() - base
    r2 = m.simulate(t, p2).to_numpy() - base
    r12 = m.simulate(t, p1 + p2).to_numpy() - base
    np.testing.assert_allclose(r12, r1 + r2, atol=1e-9)
    r_scaled = m.simulate(t, 3 * p1).to_numpy() - base
    np.testing.assert_allclose(r_scaled, 3 * r1, atol=1e-9)


@pytest.mark.parametrize("dof", [4, 5])
def test_agrees_with_solve_ivp_for_piecewise_constant_power(dof):
    m = wheel_model("dual-steel", dof=dof)
    t = np.arange(0, 4 * HOUR + 1, 600.0)
    power = profiles.steps(t, [(0, 1000.0), (3600, 4000.0), (7200, 0.0), (9000, 2500.0)])
    initial = np.full(dof, 30.0)
    ours = m.simulate(t, power, initial_c=initial, ambient_c=22.0).to_numpy()
    Binv = 1.0 / np.diag(m.B)
    x = initial.copy()
    ref = [x]
    for k in range(t.size - 1):
        c = m.load_vector(power[k], 22.0)
        sol = solve_ivp(lambda _t, T, c=c: Binv * (c - m.A @ T), (t[k], t[k + 1]), x,
                        method="DOP853", rtol=1e-12, atol=1e-10)
        x = sol.y[:, -1]
        ref.append(x)
    np.testing.assert_allclose(ours, np.array(ref), atol=1e-7)


def test_independent_of_step_size_and_grid():
    m = wheel_model("single-steel")
    coarse = np.arange(0, 4 * HOUR + 1, 30.0)
    fine = np.arange(0, 4 * HOUR + 1, 1.0)
    rng = np.random.default_rng(7)
    irregular = np.unique(np.concatenate([[0.0, 4 * HOUR], coarse, rng.uniform(0, 4 * HOUR, 500)]))
    a = m.simulate(coarse, 2500.0).to_numpy()
    b = m.simulate(fine, 2500.0).loc[coarse].to_numpy()
    c = m.simulate(irregular, 2500.0).loc[coarse].to_numpy()
    np.testing.assert_allclose(a, b, atol=1e-9)
    np.testing.assert_allclose(a, c, atol=1e-9)


def test_step_equals_simulation_of_one_interval():
    m = wheel_model("dual-cfrp")
    T0 = np.array([30.0, 90.0, 60.0, 40.0])
    one = m.step(T0, 1234.5, 3000.0, ambient_c=15.0)
    many = m.simulate(np.linspace(0, 1234.5, 50), 3000.0, initial_c=T0, ambient_c=15.0).iloc[-1]
    np.testing.assert_allclose(one, many.to_numpy(), atol=1e-9)


def test_ambient_shift_moves_every_temperature_without_heat():
    m = wheel_model("dual-steel", Q_friction=0.0, Q_hysteresis=0.0)
    ss = m.steady_state(0.0, ambient_c=-5.0)["temperature_c"]
    assert all(v == pytest.approx(-5.0) for v in ss.values())


def test_five_dof_reduces_to_four_dof_with_a_stiff_virtual_node():
    """Virtual node tied hard to the shoe, no air path of its own: the four-DoF model again."""
    four = wheel_model("dual-steel")
    five = wheel_model("dual-steel", dof=5, U_vs=1e6)
    assert five.parameters.C_s + five.parameters.C_v == pytest.approx(four.parameters.C_s)
    t = np.arange(0, 4 * HOUR + 1, 30.0)
    a = four.simulate(t, 2500.0)
    b = five.simulate(t, 2500.0)
    for state in four.states:
        np.testing.assert_allclose(b[f"{state}_c"], a[f"{state}_c"], atol=0.01)
    np.testing.assert_allclose(b["virtual_c"], b["shoe_c"], atol=0.01)


def test_five_dof_shoe_lags_the_friction_surface():
    m = wheel_model("dual-steel", dof=5)
    df = m.simulate(np.arange(0, 2 * HOUR + 1, 60.0), 2500.0)
    assert (df["virtual_c"].iloc[1:] > df["shoe_c"].iloc[1:]).all()
    assert df["shoe_c"].diff().iloc[1] < df["virtual_c"].diff().iloc[1]


def test_time_to_limit_lands_on_the_limit():
    m = wheel_model("single-aluminium")
    times = m.time_to_limit(4000.0, limits_c())
    assert times["shoe"] is None  # steady shoe is below 300 °C
    tyre_s = times["tyre"]
    assert 0 < tyre_s < 4 * HOUR
    T = m.simulate([0.0, tyre_s], 4000.0)
    assert T["tyre_c"].iloc[-1] == pytest.approx(80.0, abs=1e-5)
    earlier = m.simulate([0.0, tyre_s - 10.0], 4000.0)
    assert earlier["tyre_c"].iloc[-1] < 80.0


def test_time_to_limit_brake_on_cfrp_and_already_over():
    m = wheel_model("dual-cfrp")
    times = m.time_to_limit(4000.0, limits_c())
    assert times["shoe"] is not None and times["tyre"] is None
    hot = m.time_to_limit(0.0, {"shoe": 300.0}, initial_c=[40, 320, 100, 40])
    assert hot["shoe"] == 0.0


@pytest.mark.parametrize("grid, message", [
    ([0.0, 30.0, 30.0], "strictly increasing"),
    ([0.0, 60.0, 30.0], "strictly increasing"),
    ([[0.0, 1.0]], "1-D"),
    ([0.0, np.nan], "NaN"),
])
def test_bad_grid_is_refused(grid, message):
    with pytest.raises(ValueError, match=message):
        wheel_model("dual-steel").simulate(grid, 1000.0)


def test_bad_power_and_initial_are_refused():
    m = wheel_model("dual-steel")
    with pytest.raises(ValueError, match=">= 0 W"):
        m.simulate([0.0, 30.0], -1.0)
    with pytest.raises(ValueError, match="one value per time point"):
        m.simulate([0.0, 30.0, 60.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="4 finite values"):
        m.simulate([0.0, 30.0], 1.0, initial_c=[25.0, 25.0])
    with pytest.raises(ValueError, match=">= 0 W"):
        m.steady_state(-5.0)


@pytest.mark.parametrize("overrides, hours", [({}, 4), ({}, 200), ({"U_vs": 1e6}, 4)])
@pytest.mark.parametrize("uniform", [True, False])
def test_every_stepping_path_matches_the_closed_form(overrides, hours, uniform):
    """Array input (thermal.recurrence: one window, windows past its 500 e-folds over 200 h, stiff modes
    with U_vs = 1e6) against the scalar closed form, on uniform and uneven grids."""
    m = wheel_model("dual-steel", dof=5, **overrides)
    t = np.arange(0, hours * HOUR + 1, 60.0)
    if not uniform:
        t = np.unique(np.concatenate([t, np.random.default_rng(3).uniform(0, hours * HOUR, 300)]))
    initial = np.array([20.0, 35.0, 50.0, 30.0, 28.0])
    closed = m.simulate(t, 2500.0, initial_c=initial).to_numpy()
    recursive = m.simulate(t, np.full(t.size, 2500.0), initial_c=initial).to_numpy()
    np.testing.assert_allclose(recursive, closed, atol=1e-8)


def test_step_with_replaced_heat_sources_is_the_model_with_those_sources():
    m = wheel_model("single-steel")
    changed = wheel_model("single-steel", Q_hysteresis=350.0, Q_friction=5.0)
    T0 = np.array([30.0, 60.0, 45.0, 40.0])
    a = m.step(T0, 900.0, 2000.0, heat_w={"tyre": 350.0, "beam": 5.0})
    b = changed.step(T0, 900.0, 2000.0)
    np.testing.assert_allclose(a, b, atol=1e-10)

"""4 h braking response of every wheel: rig_daq.thermal against scipy.signal.lsim and python-control.

Same system (dT/dt = -B⁻¹A·T + B⁻¹C), same input (braking power 2.5 kW from the free-roll steady
state, constant loads as a second input held at 1), same grids (30 s and 1 s). Prints wall times
(median of repeats), the speed ratio against each peer and the largest difference in °C.
A second table runs the spec §2 drift (2506 → 2703 W, held over each interval) against lsim with
zero-order hold only: python-control interpolates inputs linearly, so it solves another problem.

    python bench/simulate.py [--repeats N]
"""

from __future__ import annotations

import argparse
import statistics
import warnings

import control
import numpy as np
from _timing import median_time
from scipy import signal

from rig_daq.thermal import all_wheels, profiles, wheel_model

POWER_W = 2500.0
AMBIENT_C = 25.0
DURATION_S = 4 * 3600.0


def state_space(m):
    binv = 1.0 / np.diag(m.B)
    a = -binv[:, None] * m.A
    b = np.column_stack([binv * m.braking_input, binv * m.load_vector(0.0, AMBIENT_C)])
    return a, b, np.eye(len(m.states)), np.zeros((len(m.states), 2))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    header = (f"{'wheel':18s} {'grid':>5s} {'points':>6s} {'ours ms':>8s} {'lsim ms':>8s} {'×lsim':>6s} "
              f"{'control ms':>10s} {'×control':>8s} {'max Δ lsim °C':>13s} {'max Δ control °C':>16s}")
    print(header)
    print("-" * len(header))
    ratios_lsim, ratios_control, worst = [], [], 0.0
    for name in all_wheels():
        m = wheel_model(name)
        a, b, c, d = state_space(m)
        sys_scipy = signal.StateSpace(a, b, c, d)
        sys_control = control.ss(a, b, c, d)
        initial = m.steady_temperatures(0.0, AMBIENT_C)
        for step in (30.0, 1.0):
            t = np.arange(0.0, DURATION_S + step / 2, step)
            u = np.column_stack([np.full(t.size, POWER_W), np.ones(t.size)])
            ours_s, ours = median_time(args.repeats, m.simulate, t, POWER_W, ambient_c=AMBIENT_C)
            lsim_s, lsim_out = median_time(args.repeats, signal.lsim, sys_scipy, u, t, X0=initial, interp=False)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ctrl_s, ctrl_out = median_time(args.repeats, control.forced_response, sys_control, t, u.T,
                                               X0=initial)
            d_lsim = float(np.max(np.abs(ours.to_numpy() - lsim_out[1])))
            d_ctrl = float(np.max(np.abs(ours.to_numpy() - np.asarray(ctrl_out.outputs).T)))
            worst = max(worst, d_lsim, d_ctrl)
            ratios_lsim.append(lsim_s / ours_s)
            ratios_control.append(ctrl_s / ours_s)
            print(f"{name:18s} {step:5.0f} {t.size:6d} {ours_s * 1e3:8.3f} {lsim_s * 1e3:8.3f} "
                  f"{lsim_s / ours_s:6.1f} {ctrl_s * 1e3:10.3f} {ctrl_s / ours_s:8.1f} {d_lsim:13.2e} {d_ctrl:16.2e}")
    print()
    print(f"speed ratio vs scipy.signal.lsim: min {min(ratios_lsim):.1f}×, median {statistics.median(ratios_lsim):.1f}×"
          " (target ≥ 10×)")
    print(f"speed ratio vs control.forced_response: min {min(ratios_control):.1f}×, "
          f"median {statistics.median(ratios_control):.1f}×")
    print(f"largest difference: {worst:.2e} °C (target < 1e-6 °C)")
    print()
    print("spec §2 drift profile (array input, zero-order hold), against scipy.signal.lsim")
    print(f"{'wheel':18s} {'grid':>5s} {'ours ms':>8s} {'lsim ms':>8s} {'×lsim':>6s} {'max Δ °C':>9s}")
    drift_ratios = []
    for name in all_wheels():
        m = wheel_model(name)
        sys_scipy = signal.StateSpace(*state_space(m))
        initial = m.steady_temperatures(0.0, AMBIENT_C)
        for step in (30.0, 1.0):
            t = np.arange(0.0, DURATION_S + step / 2, step)
            p = profiles.linear_drift(t, 2506.0, 2703.0)
            u = np.column_stack([p, np.ones(t.size)])
            ours_s, ours = median_time(args.repeats, m.simulate, t, p, ambient_c=AMBIENT_C)
            lsim_s, out = median_time(args.repeats, signal.lsim, sys_scipy, u, t, X0=initial, interp=False)
            drift_ratios.append(lsim_s / ours_s)
            diff = float(np.max(np.abs(ours.to_numpy() - out[1])))
            print(f"{name:18s} {step:5.0f} {ours_s * 1e3:8.3f} {lsim_s * 1e3:8.3f} {lsim_s / ours_s:6.1f} {diff:9.2e}")
    print(f"drift: speed ratio vs lsim min {min(drift_ratios):.1f}×, median {statistics.median(drift_ratios):.1f}×")


if __name__ == "__main__":
    main()

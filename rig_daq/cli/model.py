"""`rig-daq model …`: the lumped thermal model from the command line."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TYPE_CHECKING

from rig_daq.config import ProtocolConfig
from rig_daq.thermal import DEFAULT_AMBIENT_C, all_wheels
from rig_daq.thermal.parameters import rim_material

if TYPE_CHECKING:   # the model (scipy, pandas), numpy and matplotlib load when a command uses them
    import numpy as np

    from rig_daq.thermal.model import WheelModel

from .output import emit_json, note, table


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def _power(text: str) -> float:
    value = _number(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"braking power must be >= 0 W, got {text}")
    return value


def _positive(text: str) -> float:
    value = _number(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def _temperatures(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated temperatures in °C, e.g. 25,25,25,25; got {text!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"temperatures must be finite, got {text!r}")
    return values


def register(commands: argparse._SubParsersAction) -> None:
    top = commands.add_parser("model", help="the lumped thermal model: parameters, steady state, simulation")
    sub = top.add_subparsers(dest="model_command", required=True, metavar="ACTION")

    def action(name: str, help_text: str, handler) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("--wheel", required=True, choices=all_wheels(), metavar="WHEEL",
                       help=f"one of: {', '.join(all_wheels())}")
        p.add_argument("--dof", type=int, choices=(4, 5), default=4, help="four-DoF fit (default) or five-DoF variant")
        p.add_argument("--json", action="store_true", help="machine-readable output")
        p.set_defaults(handler=handler, prog=p.prog)
        return p

    action("params", "every parameter of a wheel's model", _params)
    p = action("steady", "steady-state temperatures and heat flows at a braking power", _steady)
    p.add_argument("--power", required=True, type=_power, metavar="WATTS", help="braking power (W)")
    p.add_argument("--ambient", type=_number, default=DEFAULT_AMBIENT_C, metavar="C",
                   help=f"ambient (°C, default {DEFAULT_AMBIENT_C:g})")

    p = action("simulate", "temperatures over time at a constant braking power", _simulate)
    p.add_argument("--power", required=True, type=_power, metavar="WATTS", help="braking power (W)")
    p.add_argument("--hours", required=True, type=_positive, metavar="H", help="duration (h)")
    p.add_argument("--initial", type=_temperatures, metavar="B,S,R,T",
                   help="initial temperatures (°C) in state order; default: free-roll steady state")
    p.add_argument("--ambient", type=_number, default=DEFAULT_AMBIENT_C, metavar="C",
                   help=f"ambient (°C, default {DEFAULT_AMBIENT_C:g})")
    p.add_argument("--step", type=_positive, default=30.0, metavar="S", help="time step (s, default 30)")
    p.add_argument("--csv", required=True, type=Path, metavar="FILE", help="where to write the series")
    p.add_argument("--plot", type=Path, metavar="FILE.png", help="also draw the series to this PNG")

    p = action("limit", "time until the brake or tyre limit is reached at a constant braking power", _limit)
    p.add_argument("--power", required=True, type=_power, metavar="WATTS", help="braking power (W)")
    p.add_argument("--initial", type=_temperatures, metavar="B,S,R,T",
                   help="initial temperatures (°C); default: free-roll steady state")
    p.add_argument("--ambient", type=_number, default=DEFAULT_AMBIENT_C, metavar="C",
                   help=f"ambient (°C, default {DEFAULT_AMBIENT_C:g})")

    p = action("max-tyre", "maximum tyre temperature (camera region A1) after a braking step", _max_tyre)
    p.add_argument("--power", required=True, type=_power, metavar="WATTS", help="braking power (W)")
    p.add_argument("--initial", required=True, type=_number, metavar="C", help="initial maximum tyre temperature (°C)")
    p.add_argument("--hours", required=True, type=_positive, metavar="H", help="duration (h)")
    p.add_argument("--step", type=_positive, default=30.0, metavar="S", help="time step of the curve (s, default 30)")
    p.add_argument("--curve", action="store_true", help="include the whole curve")


def _model(args: argparse.Namespace) -> WheelModel:
    from rig_daq.thermal import wheel_model

    m = wheel_model(args.wheel, dof=args.dof)
    initial = getattr(args, "initial", None)
    if isinstance(initial, list) and len(initial) != len(m.states):
        raise ValueError(f"argument --initial: expected {len(m.states)} temperatures "
                         f"({','.join(m.states)}), got {len(initial)}")
    return m


def _time_grid(hours: float, step_s: float) -> np.ndarray:
    import numpy as np

    end = hours * 3600.0
    if step_s > end:
        raise ValueError(f"argument --step: {step_s:g} s is longer than the run ({end:g} s)")
    n = int(math.floor(end / step_s + 1e-9))
    t = np.arange(n + 1) * step_s
    return t if math.isclose(t[-1], end, rel_tol=1e-12) else np.append(t, end)


def _params(args: argparse.Namespace) -> int:
    m = _model(args)
    params = m.parameters.as_dict()
    if args.json:
        emit_json(params)
        return 0
    units = {"U": "W/°C", "C": "J/°C", "Q": "W"}
    print(f"{m.name}, {m.dof}-DoF lumped model")
    print(table([(k, f"{v:.6g}", units[k[0]]) for k, v in params.items()], header=("parameter", "value", "unit")))
    print(f"time constants (s): {', '.join(f'{tau:.0f}' for tau in m.time_constants_s)}")
    return 0


def _steady(args: argparse.Namespace) -> int:
    m = _model(args)
    result = m.steady_state(args.power, ambient_c=args.ambient)
    if args.json:
        emit_json(result)
    else:
        print(f"{m.name} at {args.power:g} W braking, ambient {args.ambient:g} °C: steady state")
        print(table(result["temperature_c"].items(), header=("body", "°C")))
        print()
        print(table(result["heat_flow_w"].items(), header=("heat path", "W")))
    _warn_limits(m, result["temperature_c"])
    return 0


def limits_c() -> dict[str, float]:
    """The protocol's abort limits (rig.toml [protocol], spec §2 by default) by model state."""
    p = ProtocolConfig()
    return {"shoe": p.brake_limit_c, "tyre": p.tyre_limit_c}


def _warn_limits(m: WheelModel, temperature_c: dict[str, float]) -> None:
    for state, limit in limits_c().items():
        if temperature_c.get(state, -math.inf) > limit:
            note(f"{state} {temperature_c[state]:.1f} °C is above the {limit:g} °C abort limit")
    rim_limit = rim_material(m.name).max_service_c
    if rim_limit is not None and temperature_c["rim"] > rim_limit:
        note(f"rim {temperature_c['rim']:.1f} °C is above the {rim_limit:g} °C service limit of its material")


def _simulate(args: argparse.Namespace) -> int:
    m = _model(args)
    t = _time_grid(args.hours, args.step)
    df = m.simulate(t, args.power, initial_c=args.initial, ambient_c=args.ambient)
    df.insert(0, "braking_power_w", args.power)
    args.csv.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(args.csv, float_format="%.6f")
    temps = df[list(m.columns)]
    limits = limits_c()
    reached = {}
    for state, limit in limits.items():
        over = temps.index[temps[f"{state}_c"] >= limit]
        reached[state] = float(over[0]) if len(over) else None
    if args.plot:
        from rig_daq.thermal.plot import plot_temperatures

        plot_temperatures(temps, args.plot, limits_c=limits,
                          title=f"{m.name}: {args.power:g} W braking for {args.hours:g} h, "
                                f"ambient {args.ambient:g} °C ({m.dof}-DoF)")
    summary = {
        "wheel": m.name, "dof": m.dof, "braking_power_w": args.power, "hours": args.hours,
        "ambient_c": args.ambient, "step_s": args.step,
        "initial_c": {s: float(v) for s, v in zip(m.states, temps.iloc[0], strict=True)},
        "final_c": {s: float(v) for s, v in zip(m.states, temps.iloc[-1], strict=True)},
        "max_c": {s: float(v) for s, v in zip(m.states, temps.max(), strict=True)},
        "limit_reached_s": reached, "csv": str(args.csv), "plot": str(args.plot) if args.plot else None,
    }
    if args.json:
        emit_json(summary)
        return 0
    print(f"{m.name} at {args.power:g} W braking, ambient {args.ambient:g} °C, {m.dof}-DoF")
    import numpy as np

    hourly = temps[np.isclose(np.mod(temps.index, 3600.0), 0.0) | (temps.index == temps.index[-1])]
    rows = [(f"{t_s / 3600:.2f}", *row) for t_s, row in zip(hourly.index, hourly.to_numpy(), strict=True)]
    print(table(rows, header=("t (h)", *(f"{s} °C" for s in m.states))))
    for state, at in reached.items():
        if at is not None:
            print(f"{state} reaches its {limits[state]:g} °C limit at {at / 3600:.2f} h")
    print(f"wrote {args.csv}" + (f" and {args.plot}" if args.plot else ""))
    return 0


def _limit(args: argparse.Namespace) -> int:
    m = _model(args)
    times = m.time_to_limit(args.power, limits_c(), initial_c=args.initial, ambient_c=args.ambient)
    if args.json:
        emit_json({"time_to_limit_s": times, "limits_c": limits_c()})
        return 0
    print(f"{m.name} at {args.power:g} W braking, ambient {args.ambient:g} °C")
    print(table([(s, limits_c()[s], t, None if t is None else t / 3600.0) for s, t in times.items()],
                header=("body", "limit °C", "time s", "time h")))
    return 0


def _max_tyre(args: argparse.Namespace) -> int:
    from rig_daq.thermal import max_tyre_model

    model = max_tyre_model(args.wheel)
    t = _time_grid(args.hours, args.step)
    curve = model.simulate(t, args.power, initial_c=args.initial)
    result = {"wheel": args.wheel, "braking_power_w": args.power, "initial_c": args.initial,
              "hours": args.hours, "max_tyre_c": float(curve.iloc[-1]),
              "rise_c": float(curve.iloc[-1] - args.initial),
              "steady_max_tyre_c": args.initial + args.power / model.K_w_per_c}
    if args.curve:
        result["curve"] = [{"t_s": float(k), "max_tyre_c": float(v)} for k, v in curve.items()]
    if curve.max() > model.validated_up_to_c:
        note(f"{curve.max():.1f} °C is beyond the {model.validated_up_to_c:g} °C the model was validated to")
    if args.json:
        emit_json(result)
        return 0
    print(f"{args.wheel}: maximum tyre temperature after a {args.power:g} W braking step "
          f"(τ1 {model.tau1_s:g} s, τ2 {model.tau2_s:g} s, K {model.K_w_per_c:g} W/°C)")
    print(table([("after", f"{args.hours:g} h", result["max_tyre_c"]),
                 ("steady", "", result["steady_max_tyre_c"])], header=("", "", "°C")))
    if args.curve:
        print()
        print(table([(k / 3600.0, v) for k, v in curve.items()], header=("t (h)", "max tyre °C")))
    return 0

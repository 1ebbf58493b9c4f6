"""`rig-daq plan new|list|show|accept`: the lab's programme of tests, cell by cell (wheel × power ×
repeat); `rig-daq run --plan NAME` runs its next cell."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rig_daq.config import RigConfig, load_config, with_rig

from .output import emit_json, table


def _powers(text: str) -> list[float]:
    try:
        return [float(p) for p in text.split(",") if p.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"powers are numbers in W separated by commas, got {text!r}") from None


def _wheels(text: str) -> list[str]:
    return [w.strip() for w in text.split(",") if w.strip()]


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("plan", help="a programme of tests: wheels × powers × repeats, and where it stands",
                            description="A plan of cells (wheel × braking power × repeat) kept in the data folder "
                                        "(DIR/plans/NAME.json). `rig-daq run --plan NAME` runs its next cell; when "
                                        "the last one is done, its runs are fitted (as rig-daq analyze) and the "
                                        "report kept in DIR/plans/NAME.report/.")
    actions = p.add_subparsers(dest="action", required=True, metavar="ACTION", parser_class=type(p))
    new = actions.add_parser("new", help="make a plan")
    new.add_argument("name", metavar="NAME")
    new.add_argument("--wheels", required=True, type=_wheels, metavar="W1,W2,…")
    new.add_argument("--powers", required=True, type=_powers, metavar="P1,P2,…", help="braking powers (W)")
    new.add_argument("--repeats", type=int, default=1, metavar="N", help="tests of each wheel and power (default 1)")
    new.add_argument("--free-roll-h", type=float, metavar="H", help="free-roll time (default: [protocol] free_roll_h)")
    new.add_argument("--braking-h", type=float, metavar="H", help="braking time (default: [protocol] braking_h)")
    new.add_argument("--config", type=Path, metavar="rig.toml", help="the rig's limits and defaults (default: the "
                                                                     "built-in protocol)")
    new.add_argument("--rig", metavar="NAME", help="the rig's name (default: [rig] name, else the host name)")
    new.set_defaults(handler=_new)
    listing = actions.add_parser("list", help="the data folder's plans and where each stands")
    show = actions.add_parser("show", help="one plan, cell by cell")
    show.add_argument("name", metavar="NAME")
    accept = actions.add_parser("accept", help="take an aborted cell's run as its result (a reason is required)")
    accept.add_argument("name", metavar="NAME")
    accept.add_argument("--run", required=True, metavar="RUN_ID", help="the cell's aborted run")
    accept.add_argument("--reason", required=True, metavar="TEXT", help="why the run stands (kept in the plan)")
    accept.add_argument("--config", type=Path, metavar="rig.toml",
                        help="the rig's store and [notify] (for the fit and its word once the plan is done)")
    accept.set_defaults(handler=_accept)
    listing.set_defaults(handler=_list)
    show.set_defaults(handler=_show)
    for sub in (new, listing, show, accept):
        sub.add_argument("--data-dir", required=True, type=Path, metavar="DIR", help="the rig's data folder")
        sub.add_argument("--json", action="store_true")
        sub.set_defaults(prog=sub.prog)


def _new(args: argparse.Namespace) -> int:
    from rig_daq.plan import new_plan, publish_plan

    from .run import _login

    config = with_rig(load_config(args.config) if args.config else RigConfig(), args.rig)
    plan = new_plan(args.data_dir, args.name, args.wheels, args.powers, args.repeats, args.free_roll_h,
                    args.braking_h, config.protocol, config.rig.resolved, _login())
    problem = publish_plan(args.data_dir, plan.name, config.store.path)
    if problem:
        print(f"warning: {problem}", file=sys.stderr)
    if args.json:
        return _show(args)
    cells = plan.cells()
    print(f"plan {plan.name}: {_count(len(cells), 'cell')} ({_count(len(plan.wheels), 'wheel')} × "
          f"{_count(len(plan.powers_w), 'power')} × {_count(plan.repeats, 'repeat')}), "
          f"{plan.free_roll_h:g} h free roll and {plan.braking_h:g} h braking each: about "
          f"{len(cells) * (plan.free_roll_h + plan.braking_h):g} h of rig time")
    print(f"run its cells one by one: rig-daq run --plan {plan.name} --out {args.data_dir} (with --sim or --config)")
    return 0


def _count(n: int, what: str) -> str:
    return f"{n} {what}{'' if n == 1 else 's'}"


def _list(args: argparse.Namespace) -> int:
    from rig_daq.plan import list_plans, runs_of
    from rig_daq.plan.view import plan_view

    runs = runs_of(args.data_dir)
    views = [plan_view(args.data_dir, plan, figures=False, runs=runs) for plan in list_plans(args.data_dir)]
    if args.json:
        emit_json([{k: v[k] for k in ("name", "rig", "counts", "complete", "done")} for v in views])
        return 0
    if not views:
        print(f"no plan in {args.data_dir} (rig-daq plan new NAME --wheels … --powers … --data-dir {args.data_dir})")
        return 0
    print(table([(v["name"], len(v["cells"]), v["counts"]["done"], v["counts"]["aborted"], v["counts"]["running"],
                  _next(v)) for v in views], header=("plan", "cells", "done", "aborted", "running", "next")))
    return 0


def _next(view: dict) -> str:
    n = view["next"]
    if n is None:
        done = view["done"] or {}
        return f"none: every cell is done; the fit: {done.get('outcome', 'not made yet')}"
    return f"{n['wheel']} at {n['power_w']:g} W, repeat {n['repeat']}"


def _show(args: argparse.Namespace) -> int:
    from rig_daq.plan import load_plan
    from rig_daq.plan.view import plan_view

    view = plan_view(args.data_dir, load_plan(args.data_dir, args.name))
    if args.json:
        emit_json(view)
        return 0

    def figure(cell: dict, key: str) -> str:
        value = (cell.get("figures") or {}).get(key)
        return "—" if value is None else f"{value:.1f}"

    print(f"plan {view['name']} (rig {view['rig']}): {view['counts']['done']} of {len(view['cells'])} cells done; "
          f"{view['free_roll_h']:g} h free roll, {view['braking_h']:g} h braking")
    print(table([(c["wheel"], f"{c['power_w']:g}", c["repeat"], c["status"], c["run_id"] or "—",
                  figure(c, "shoe_max_c"), figure(c, "tyre_avg_max_c"),
                  (c.get("figures") or {}).get("trip") or ("accepted: " + c["accepted"]["reason"] if c["accepted"]
                                                           else "—"))
                 for c in view["cells"]],
                header=("wheel", "power W", "repeat", "status", "run", "max shoe °C", "max tyre °C", "trip")))
    print(f"next: {_next(view)}")
    done = view["done"]
    if done and done.get("report"):
        print(f"report: {args.data_dir / done['report'] / 'report.md'} (overall RMSE {done['rmse_pct']:.2f} %)")
    elif done and done.get("reason"):
        print(f"not fitted: {done['reason']}")
    return 0


def _accept(args: argparse.Namespace) -> int:
    from rig_daq.plan import Cell
    from rig_daq.plan.cells import accept
    from rig_daq.plan.finish import after_test

    from .run import _login

    config = load_config(args.config) if args.config else RigConfig()
    entry = accept(args.data_dir, args.name, args.run, args.reason, _login())
    if args.json:
        emit_json(entry)
    else:
        print(f"plan {args.name}: run {args.run} accepted for {Cell.from_json(entry).label} ({args.reason})")
    after_test(args.data_dir, args.name, config, say=lambda text: print(text, file=sys.stderr))
    return 0

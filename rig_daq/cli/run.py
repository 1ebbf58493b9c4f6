"""`rig-daq run`: the alpine-braking test against the simulator (--sim) or the rig (--config)."""

from __future__ import annotations

import argparse
import getpass
import os
import signal
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

from rig_daq.config import ProtocolConfig, RigConfig, load_config, with_rig, with_store
from rig_daq.thermal import all_wheels

from .output import emit_json, quantity, table

if TYPE_CHECKING:
    from rig_daq.plan import NextTest
    from rig_daq.protocol import AlpineTest
    from rig_daq.schema import RunMeta

# The test's modules (the protocol, the drivers, pandas) load when a test runs, not for every command.

EXIT_COMPLETED, EXIT_ERROR, EXIT_USAGE, EXIT_ABORTED = 0, 1, 2, 3


_FAULTS = "fault drills (--sim --fault KIND@WHEN; WHEN: 5h, 90m, 30s, braking+5m, …):"


class _RunHelp(argparse.RawDescriptionHelpFormatter):
    """Lists the simulator's drills when help is asked for, not on every run (the lab path never loads them)."""

    def add_text(self, text: str | None) -> None:
        from rig_daq.rig import fault_help

        super().add_text(f"{text}\n{fault_help()}" if text is _FAULTS else text)


def register(commands: argparse._SubParsersAction) -> None:
    protocol = ProtocolConfig()
    p = commands.add_parser("run", help="run the alpine-braking test and write a run folder",
                            formatter_class=_RunHelp,
                            description="Run the alpine-braking test (spec §2): checks, 20 kN, 20 km/h, free roll, "
                                        "braking at constant driving power, safe stop. Exit 0 completed, 3 aborted "
                                        "by a limit or fault, 1 error, 2 bad usage.",
                            epilog=_FAULTS)
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--sim", action="store_true", help="against the built-in simulator, on simulated time")
    where.add_argument("--config", type=Path, metavar="rig.toml", help="the lab rig described in this file")
    p.add_argument("--wheel", choices=all_wheels(), metavar="WHEEL",
                   help=f"{', '.join(all_wheels())}; with --plan, the wheel on the rig (it must be the cell's)")
    p.add_argument("--power", type=float, metavar="WATTS", help="braking power (W)")
    p.add_argument("--plan", metavar="NAME", help="run the next cell of this test plan (rig-daq plan): its wheel, "
                                                  "power and durations; confirm the wheel when it changes")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="data folder; the run gets a folder in it")
    p.add_argument("--free-roll-h", type=float, metavar="H", help="free-roll time (default 4 h)")
    p.add_argument("--braking-h", type=float, metavar="H", help="braking time (default 4 h)")
    p.add_argument("--ambient", type=float, metavar="C", help="simulated ambient (°C, --sim only; default 25)")
    p.add_argument("--dof", type=int, choices=(4, 5), default=4, help="simulated plant model (--sim only)")
    p.add_argument("--plant", choices=("lumped", "physical"), default="lumped",
                   help="--sim only: the simulator's thermal physics: the lumped model itself (default) or the "
                        "physical plant, which is not the model (docs/physical-plant.md)")
    p.add_argument("--nominal", action="store_true", help="--sim --plant physical: the lab without its drift of "
                                                         "the air and day-to-day variation")
    p.add_argument("--seed", type=int, default=0, help="simulator noise seed, and the physical plant's lab day "
                                                       "(--sim only)")
    p.add_argument("--speed", type=float, metavar="X", help="--sim only: simulated time at most X times real time "
                                                             "(default: as fast as the machine goes)")
    p.add_argument("--operator", default="", help="who runs the test")
    p.add_argument("--specimen", default="", metavar="ID", help="the wheel's serial or specimen number (the report's "
                                                                "test item)")
    p.add_argument("--notes", default="", help="free text kept in run.json")
    p.add_argument("--brake-limit", type=float, metavar="C",
                   help=f"lower the brake limit (the protocol's {protocol.brake_limit_c:g} °C)")
    p.add_argument("--tyre-limit", type=float, metavar="C",
                   help=f"lower the average tyre limit (the protocol's {protocol.tyre_limit_c:g} °C)")
    p.add_argument("--fault", action="append", default=[], metavar="KIND@WHEN",
                   help="with --sim: inject this fault at that time (repeatable; the list is below)")
    p.add_argument("--override-limits", metavar="REASON", help="allow raising a limit; the reason is logged")
    p.add_argument("--allow-warm-start", metavar="REASON",
                   help="start though a thermocouple is more than [protocol] start_within_c above ambient; the "
                        "reason is logged, and the fit leaves the run out unless asked")
    p.add_argument("--rig", metavar="NAME", help="this rig's name in run ids and the store (default: [rig] name, "
                                                 "else the host name)")
    p.add_argument("--store", type=Path, metavar="DIR", help="publish the finished run to this store (default: "
                                                             "[store] root of rig.toml, if any)")
    p.add_argument("--json", action="store_true", help="print run.json at the end (progress goes to stderr)")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.set_defaults(handler=_run, prog=p.prog)


def _summary(folder: Path, stored: str) -> None:
    """The run's key figures (`RunRecord.figures`: what the store's catalog holds of it)."""
    from rig_daq.figures import DRIFT_WINDOW_S
    from rig_daq.record import RunRecord

    record = RunRecord(folder)
    row, meta = record.figures(), record.meta
    window = f"{DRIFT_WINDOW_S / 60:g} min"

    def celsius(value: float | None, limit: float | None) -> str:
        return "—" if value is None else f"{value:.1f} °C (limit {limit:g})"

    rows = [("outcome", meta.outcome), ("reason", meta.abort_reason or "—"), ("run folder", str(folder)),
            ("test time", "—" if row["test_time_s"] is None else f"{row['test_time_s'] / 3600:.2f} h"),
            ("free-roll power", quantity(meta.setpoints.free_roll_power_w, unit="W"))]
    if row["braking_power_start_w"] is not None:
        rows += [(f"braking power, first {window}", f"{row['braking_power_start_w']:.0f} W"),
                 (f"braking power, last {window}", f"{row['braking_power_end_w']:.0f} W")]
    rows += [("max shoe", celsius(row["shoe_max_c"], meta.limits.brake_c)),
             ("max tyre (L1)", celsius(row["tyre_avg_max_c"], meta.limits.tyre_c)),
             ("samples", f"plc {row['rows_plc']}, thermocouples {row['rows_thermocouples']}, "
                         f"camera {row['rows_thermal']}"), ("store", stored)]
    print(table(rows))


# each signal's abort reason, and whether a person sent it (Ctrl-C is; systemd's SIGTERM may not be)
SIGNALS = {signal.SIGINT: ("operator interrupt", True), signal.SIGTERM: ("terminated (SIGTERM)", False)}


def _login() -> str:
    """Who runs `rig-daq run`: the login name (run.json's started_by)."""
    try:
        return getpass.getuser()
    except (KeyError, OSError):   # no name for this uid (a container)
        return f"uid {os.getuid()}" if hasattr(os, "getuid") else "unknown"


@contextmanager
def signals_abort(abort: Callable[[str, bool], None]) -> Iterator[None]:
    """Ctrl-C and SIGTERM ask the test to stop safely, as the REST abort does, instead of raising
    KeyboardInterrupt wherever the main thread happens to be: landing inside python-snap7's or
    pymodbus's exchange it leaves the socket out of step, and the safe stop's first write then
    fails (125 of 400 such interrupts in one trial, design notes). A second signal is answered
    with a line saying the safe stop goes on. ``abort(reason, by_a_person)``."""
    asked: list[int] = []

    def handler(signum: int, _frame: object) -> None:
        if asked:
            print("rig-daq run: the safe stop is in progress; wait for it (if this process is killed, the PLC's "
                  "heartbeat watchdog releases the brake and drops the load)", file=sys.stderr, flush=True)
            return
        asked.append(signum)
        abort(*SIGNALS[signum])

    before = {s: signal.signal(s, handler) for s in SIGNALS}
    try:
        yield
    finally:
        for s, h in before.items():
            signal.signal(s, h)


def _run(args: argparse.Namespace) -> int:
    from drivers.s7 import PlcError
    from rig_daq.notify import RunWarnings, outbox_of, tell_ended
    from rig_daq.notify.sender import Sender, drain
    from rig_daq.protocol import AlpineTest, RequestError, TestRequest
    from rig_daq.rig import checked, make_rig
    from rig_daq.schema import Person, RunMeta

    from .progress import TestProgress

    if not args.sim and (args.ambient is not None or args.dof != 4 or args.speed is not None
                         or args.plant != "lumped" or args.nominal):
        raise ValueError("--ambient, --dof, --plant, --nominal and --speed describe the simulator: use them with --sim")
    if args.nominal and args.plant != "physical":
        raise ValueError("--nominal turns the physical plant's lab off: use it with --plant physical")
    if args.speed is not None and not 0 < args.speed <= 1e6:
        raise ValueError(f"--speed {args.speed:g}: must be > 0 (times real time) and at most 1e6")
    if args.fault and not args.sim:
        raise ValueError("--fault drills the simulator: use it with --sim")
    if args.plan is None and (args.wheel is None or args.power is None):
        raise ValueError("give --wheel and --power, or --plan NAME for a test plan's next cell")
    config = with_store(with_rig(RigConfig() if args.sim else load_config(args.config), args.rig), args.store)
    store = config.store.path   # a bad value above: exit 2 before anything connects
    upcoming = None
    if args.plan is not None:
        from rig_daq.plan import load_plan, next_test, runs_of

        plan = load_plan(args.out, args.plan)   # no such plan: nothing written
        if (code := _settle_earlier(args, config)) is not None:
            return code
        upcoming = next_test(plan, runs_of(args.out), power_w=args.power, free_roll_h=args.free_roll_h,
                             braking_h=args.braking_h)
        _confirm_wheel(upcoming, args.wheel)
        cell = upcoming.cell
        args.wheel, args.power, args.free_roll_h, args.braking_h = (cell.wheel, cell.power_w, plan.free_roll_h,
                                                                    plan.braking_h)
    request = TestRequest(args.wheel, args.power, args.free_roll_h, args.braking_h, args.operator, args.notes,
                          args.brake_limit, args.tyre_limit, args.override_limits, args.allow_warm_start,
                          args.specimen)
    rig = make_rig("sim", config, process=True, dof=args.dof, seed=args.seed, ambient_c=args.ambient,
                   speed=args.speed, plant=args.plant, nominal=args.nominal) if args.sim \
        else make_rig("lab", config, config_path=str(args.config))
    try:
        filled, _, drills = checked(rig, request, args.fault, config.protocol)
    except RequestError as exc:
        raise ValueError(str(exc)) from None
    args.out.mkdir(parents=True, exist_ok=True)
    outbox = outbox_of(args.out, config)
    if (code := _settle_earlier(args, config)) is not None:
        return code
    progress = TestProgress(filled.free_roll_h, filled.braking_h, args.quiet, braking_power_w=filled.braking_power_w)
    # what earlier commands could not send goes during the test, from a thread of its own
    sender = Sender(outbox, config.notify).start() if config.notify.targets else None
    warn = RunWarnings(args.out, config)   # a file into the outbox, once a run, never raising
    try:
        with rig.open(filled, drills) as session:
            login = Person(_login())
            test = AlpineTest(session.io, request, args.out,
                              progress=lambda status: (progress(status), warn(status, lambda: test.folder.meta)),
                              meta={**session.meta, "started_by": login,
                                    **({"plan": upcoming.run_json()} if upcoming else {})},
                              hooks=session.hooks, store=store)
            test.tell = progress.event
            with signals_abort(lambda reason, person: test.abort(reason, by=login if person else None)):
                result = test.run()
    except PlcError as exc:
        progress.close()
        print(f"{args.prog}: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    progress.close()
    folder = args.out / result["id"]
    if sender is not None:
        sender.stop()
        tell_ended(args.out, config, RunMeta.from_json(result))
    if args.json:
        emit_json(result)
    else:
        _summary(folder, _stored_words(store, test, RunMeta.from_json(result)))
    if upcoming is not None:
        _plan_after(args.out, upcoming.plan.name, config)
    if sender is not None:
        _notified(drain(outbox, config.notify, within_s=2 * config.notify.smtp.timeout_s), args.out)
    return EXIT_COMPLETED if result["outcome"] == "completed" else EXIT_ABORTED


def _stored_words(store: Path | None, test: AlpineTest, meta: RunMeta) -> str:
    """Whether the finished run went to the lab's store, in words."""
    if store is None:
        return "not published: no store ([store] root in rig.toml, or --store DIR)"
    if test.settled is not None:
        return test.settled
    from rig_daq.store.publish import rig_folder

    return f"published to {rig_folder(store, meta.rig) / meta.id}"


def _settle_earlier(args: argparse.Namespace, config: RigConfig) -> int | None:
    """Earlier runs left "running" by a process that is gone: marked interrupted, settled and told;
    EXIT_ERROR when a test is in progress in this data folder."""
    from rig_daq.notify import tell_ended
    from rig_daq.runfolder import active_run, recover_interrupted
    from rig_daq.store import note_in_events, settle

    for run in recover_interrupted(args.out):
        print(f"note: run {run.id} was interrupted; marked so in its run.json", file=sys.stderr)
        settle(args.out / run.id, config.store.path, note_in_events(args.out / run.id))
        tell_ended(args.out, config, run)
    busy = active_run(args.out)
    if busy is not None:
        print(f"{args.prog}: error: run {busy[0].id} is in progress (pid {busy[1]}); one test at a time",
              file=sys.stderr)
        return EXIT_ERROR
    return None


def _confirm_wheel(upcoming: NextTest, wheel: str | None) -> None:
    """The wheel is a person's word: --wheel, or asked at a terminal when it changes from the last test's."""
    from rig_daq.plan import PlanError, confirm_wheel

    try:
        confirm_wheel(upcoming, wheel)
    except PlanError:
        if wheel is not None or not sys.stdin.isatty():
            raise
        cell = upcoming.cell
        answer = input(f"plan {upcoming.plan.name}: the next cell is {cell.label}; {upcoming.before_words}.\n"
                       f"Is the {cell.wheel} wheel mounted on the rig? [y/N] ")
        if answer.strip().lower() not in ("y", "yes"):
            raise ValueError(f"the {cell.wheel} wheel was not confirmed; nothing was started") from None


def _plan_after(data_dir: Path, name: str, config: RigConfig) -> None:
    """After a plan's test: the plan's state in a line, the plan file to the store, and its fit when
    this was the last cell (the plan's report, announced)."""
    from rig_daq.plan import DONE, load_plan, runs_of, states
    from rig_daq.plan.finish import after_test

    cells = states(load_plan(data_dir, name), runs_of(data_dir))
    print(f"plan {name}: {sum(c.status == DONE for c in cells)} of {len(cells)} cells done "
          f"(rig-daq plan show {name} --data-dir {data_dir})", file=sys.stderr)
    after_test(data_dir, name, config, say=lambda text: print(text, file=sys.stderr))


def _notified(left: list, data_dir: Path) -> None:
    """One line for word that could not be sent yet: it waits in the outbox for the next command or the service."""
    for message in left:
        print(f"note: the notification {message.id} ({message.event}) has not reached "
              f"{', '.join(message.pending)} yet; kept in {data_dir}/.notify (see its log.csv)", file=sys.stderr)

"""Entry point of the `rig-daq` command: sub-commands and exit codes."""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Sequence

from rig_daq import __version__

from . import analyze, camera, check, export, legacy, model, notify, plan, plc, run, schema, serve, store, users

# Exit codes shared by every sub-command.
EXIT_OK = 0
EXIT_ERROR = 1
EXIT_USAGE = 2


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error (no usage dump) and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def build_parser() -> Parser:
    parser = Parser(prog="rig-daq", description="Rolling-road brake test rig: control, acquisition, models.")
    parser.add_argument("--version", action="version", version=f"rig-daq {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=Parser)
    model.register(commands)
    camera.register(commands)
    run.register(commands)
    serve.register(commands)
    analyze.register(commands)
    plc.register(commands)
    check.register(commands)
    legacy.register(commands)
    schema.register(commands)
    store.register(commands)
    export.register(commands)
    users.register(commands)
    notify.register(commands)
    plan.register(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    # a warning (a run folder's cut last row, …) as one line of the command's, not Python's file:line form
    python_form, warnings.formatwarning = warnings.formatwarning, lambda message, *_, **__: \
        f"{args.prog}: warning: {message}\n"
    try:
        return int(args.handler(args) or EXIT_OK)
    except ValueError as exc:  # bad input found past argument parsing: nothing was written
        print(f"{args.prog}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        print(f"{args.prog}: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    finally:
        warnings.formatwarning = python_form


if __name__ == "__main__":
    raise SystemExit(main())

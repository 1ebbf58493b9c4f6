"""`rig-daq notify test|send`: one message to every address of `[notify]`, with what each server
answered; and what a data folder's outbox still holds, sent now."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rig_daq.config import load_config

from .output import table


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("notify", help="notifications: a test message, or the outbox sent now")
    sub = p.add_subparsers(dest="notify_command", required=True, metavar="ACTION", parser_class=type(p))
    test = sub.add_parser("test", help="send one message to every address in [notify] and say what each answered")
    test.add_argument("--config", required=True, type=Path, metavar="rig.toml")
    test.set_defaults(handler=_test, prog=test.prog)
    send = sub.add_parser("send", help="send what a data folder's outbox still holds (what earlier tries missed)")
    send.add_argument("--config", required=True, type=Path, metavar="rig.toml")
    send.add_argument("--data-dir", required=True, type=Path, metavar="DIR")
    send.set_defaults(handler=_send, prog=send.prog)


def _test(args: argparse.Namespace) -> int:
    from rig_daq.notify.deliver import send
    from rig_daq.notify.outbox import Message

    config = load_config(args.config)
    targets = config.notify.targets
    if not targets:
        raise ValueError(f"{args.config} names no one to notify: set [notify] email = [...] or webhooks = [...]")
    rig = config.rig.resolved
    message = Message("test", f"rig {rig}: a test message from rig-daq notify test",
                      {"event": "test", "rig": rig}, dict.fromkeys(targets, ""))
    answers = [(target, send(target, message, config.notify)) for target in targets]
    print(table([(t, "sent" if error is None else f"failed: {error}") for t, error in answers],
                header=("to", "answer")))
    return 0 if all(error is None for _, error in answers) else 1


def _send(args: argparse.Namespace) -> int:
    from rig_daq.notify import outbox_of
    from rig_daq.notify.sender import deliver_due

    config = load_config(args.config)
    outbox = outbox_of(args.data_dir, config)
    tried = deliver_due(outbox, config.notify, now=float("inf"))   # every message now, not at its next try
    left = outbox.messages()
    print(f"{tried} message(s) tried; {len(left)} still to send (see {outbox.log_path})")
    for message in left:
        print(f"  {message.id} {message.event}: not yet to {', '.join(message.pending)}", file=sys.stderr)
    return 0 if not left else 1

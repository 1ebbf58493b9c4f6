"""`rig-daq users add|list|remove|token`: the service's named users (rig_daq.service.users)."""

from __future__ import annotations

import argparse
from pathlib import Path

from rig_daq.config import load_config
from rig_daq.service.users import ROLES

from .output import emit_json, table


def _file(args: argparse.Namespace) -> Path:
    if args.file is not None:
        return args.file
    if args.config is not None:
        return load_config(args.config).service.users_path()
    raise ValueError("say which users file: --file FILE, or --config rig.toml (its [service] users_file)")


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("users", help="named users of rig-daq serve, with roles and tokens",
                            description="Named users of `rig-daq serve --users FILE`: a viewer reads everything, an "
                                        "operator also starts tests and drills, an admin also manages users; every "
                                        "signed-in user may abort. A token is shown once, when made.")
    sub = p.add_subparsers(dest="action", required=True)
    for name, helptext in (("add", "make a user and print its token (once)"), ("list", "the users and roles"),
                           ("remove", "remove a user (its token is refused within seconds)"),
                           ("token", "a new token for a user; the old one dies")):
        c = sub.add_parser(name, help=helptext, description=helptext)
        if name != "list":
            c.add_argument("name")
        if name == "add":
            c.add_argument("--role", required=True, choices=ROLES)
        c.add_argument("--file", type=Path, metavar="FILE", help="the users file (mode 0600)")
        c.add_argument("--config", type=Path, metavar="rig.toml", help="use its [service] users_file")
        c.add_argument("--json", action="store_true")
        c.set_defaults(handler=_users, prog=c.prog)


def _users(args: argparse.Namespace) -> int:
    from rig_daq.service.users import UsersError, UsersFile

    users = UsersFile(_file(args))
    try:
        if args.action == "add":
            token = users.add(args.name, args.role)
            out = {"name": args.name, "role": args.role, "token": token}
        elif args.action == "token":
            out = {"name": args.name, "token": users.new_token(args.name)}
        elif args.action == "remove":
            users.remove(args.name)
            out = {"removed": args.name}
        else:
            listed = users.list()
            if args.json:
                emit_json(listed)
            else:
                print(table([(u["name"], u["role"], u["created_utc"]) for u in listed], header=("user", "role", "made"))
                      if listed else f"no users in {users.path}")
            return 0
    except UsersError as exc:
        raise ValueError(str(exc)) from None
    if args.json:
        emit_json(out)
    elif "token" in out:
        print(f"{out['name']}: token {out['token']}\n(shown once: give it to {out['name']}, who sets RIG_DAQ_TOKEN "
              "or pastes it into the dashboard)")
    else:
        print(f"removed {out['removed']}")
    return 0

"""`rig-daq serve` and the client commands that talk to it (start, status, abort, watch)."""

from __future__ import annotations

import argparse
import functools
import json
import os
import secrets
import signal
import ssl
import subprocess
import sys
from pathlib import Path

from rig_daq.config import RIG_OPEN_TIMEOUT_S, ProtocolConfig, RigConfig, check_token, load_config, with_rig, with_store

from .output import emit_json, estimate_words, table

DEFAULT_URL = "http://127.0.0.1:8000"
ANSWER_TIMEOUT_S = 10.0   # connect, and an answer to anything but a start
START_TIMEOUT_S = RIG_OPEN_TIMEOUT_S + 15.0   # a start's answer: the service waits for the rig to open first


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("serve", help="serve tests over HTTP (REST API, OpenAPI at /docs)",
                            description="Serve the rig over HTTP. Needs a token (RIG_DAQ_TOKEN or [service] token) "
                                        "unless --sim, which makes one and prints it.")
    p.add_argument("--sim", action="store_true", help="the rig is the built-in simulator (in processes of its own)")
    p.add_argument("--config", type=Path, metavar="rig.toml")
    p.add_argument("--data-dir", type=Path, metavar="DIR", help="where run folders go (default: the config's)")
    p.add_argument("--host", help="bind address (default 127.0.0.1)")
    p.add_argument("--port", type=int, help="TCP port (default 8000)")
    p.add_argument("--speed", type=float, default=1.0, help="simulated time per real second (--sim; default 1)")
    p.add_argument("--plant", choices=("lumped", "physical"), default="lumped",
                   help="--sim: the simulator's thermal physics (default lumped; docs/physical-plant.md)")
    p.add_argument("--rig", metavar="NAME", help="this rig's name in run ids and the store (default: [rig] name, "
                                                 "else the host name)")
    p.add_argument("--store", type=Path, metavar="DIR", help="the lab's store finished runs are published to "
                                                             "(default: [store] root)")
    p.add_argument("--users", type=Path, metavar="FILE", help="named users (rig-daq users …; default: [service] "
                                                                 "users_file, else users.json beside the data folder)")
    p.add_argument("--tls-cert", type=Path, metavar="FILE", help="PEM certificate (chain): serve HTTPS "
                                                                  "(default: [service] tls_cert)")
    p.add_argument("--tls-key", type=Path, metavar="FILE", help="its PEM key (default: [service] tls_key)")
    p.add_argument("--api-docs", action="store_true", help="serve the OpenAPI description and its pages (/docs, "
                                                           "/redoc, /openapi.json; off by default)")
    p.set_defaults(handler=_serve, prog=p.prog)

    for name, helptext, handler in (("start", "start a test on a running server", _start),
                                    ("status", "what the rig and the runs are doing", _status),
                                    ("abort", "safe stop of the running (or the named) test", _abort),
                                    ("watch", "live phase and temperatures of a test", _watch)):
        c = commands.add_parser(name, help=helptext, description=helptext + " (token from RIG_DAQ_TOKEN)")
        c.add_argument("--url", default=os.environ.get("RIG_DAQ_URL", DEFAULT_URL), help=f"default {DEFAULT_URL}")
        c.add_argument("--ca", type=Path, metavar="FILE", help="the lab's CA certificate (PEM), for an https:// URL "
                                                               "whose certificate it signed")
        c.set_defaults(handler=handler, prog=c.prog)
        if name == "start":
            c.add_argument("--wheel", help="the wheel; with --plan, the wheel on the rig (confirmed when it changes)")
            c.add_argument("--power", type=float, metavar="WATTS")
            c.add_argument("--plan", metavar="NAME", help="start the next cell of this test plan (rig-daq plan)")
            c.add_argument("--specimen", default="", metavar="ID", help="the wheel's serial or specimen number")
            c.add_argument("--free-roll-h", type=float)
            c.add_argument("--braking-h", type=float)
            c.add_argument("--operator", default="")
            c.add_argument("--notes", default="")
            c.add_argument("--fault", action="append", default=[], metavar="KIND@WHEN",
                           help="a fault drill, when the server runs the simulator (repeatable; "
                                "`rig-daq run --help` lists them)")
            c.add_argument("--allow-warm-start", metavar="REASON",
                           help="start though the wheel is not yet cold (as `rig-daq run --allow-warm-start`)")
        if name in ("abort", "watch"):
            c.add_argument("run_id", nargs="?", help="default: the running test")
        if name in ("start", "status"):
            c.add_argument("--json", action="store_true")


def _compile_fit_ahead() -> None:
    """The annealing cost compiled (or found cached) in a process of its own at low priority, so
    that the first fit after start-up does not wait ~9 s for numba (rig_daq.analysis.fastcost)."""
    nice = (lambda: os.nice(19)) if hasattr(os, "nice") else None
    try:
        subprocess.Popen([sys.executable, "-m", "rig_daq.analysis.fastcost"], stdin=subprocess.DEVNULL,
                         stdout=subprocess.DEVNULL, preexec_fn=nice)
    except OSError as exc:   # the fit then compiles when first run, and says so
        print(f"rig-daq serve: warning: could not compile the fit ahead: {exc}", flush=True)


def _serve(args: argparse.Namespace) -> int:
    import uvicorn

    from rig_daq.service.access import proxy_options
    from rig_daq.service.app import create_app
    from rig_daq.service.manager import RunManager
    from rig_daq.service.tls import check_pair, loopback
    from rig_daq.service.users import Directory, UsersError

    config = with_store(with_rig(load_config(args.config) if args.config else RigConfig(), args.rig), args.store)
    if not args.sim and args.config is None:
        raise ValueError("give --config rig.toml for the lab rig, or --sim for the simulator")
    if args.speed <= 0:
        raise ValueError(f"--speed must be > 0, got {args.speed}")
    if args.plant != "lumped" and not args.sim:
        raise ValueError("--plant chooses the simulator's physics: use it with --sim")
    service = config.service
    host, port = args.host or service.host, args.port or service.port
    data_dir = args.data_dir or Path(service.data_dir)
    users_file = args.users or service.users_path(args.data_dir)
    cert, key = args.tls_cert or service.tls_cert, args.tls_key or service.tls_key
    if (cert is None) != (key is None):
        raise ValueError("TLS needs both --tls-cert and --tls-key (or [service] tls_cert and tls_key)")
    if cert is not None:
        expires = check_pair(cert, key)
        print(f"rig-daq serve: HTTPS with {cert} (valid until {expires:%Y-%m-%d})", flush=True)
    token = os.environ.get("RIG_DAQ_TOKEN") or service.token
    check_token(token, "the service token (RIG_DAQ_TOKEN or [service] token)")   # ConfigError: exit 2
    try:
        directory = Directory(users_file, token)
    except UsersError as exc:
        raise ValueError(f"users file: {exc}") from None
    if directory.empty:
        if not args.sim:
            raise ValueError(f"no one can sign in: add users (rig-daq users add NAME --role admin --file "
                             f"{users_file}) or set RIG_DAQ_TOKEN / [service] token (the rig is not served without)")
        token = secrets.token_urlsafe(24)
        directory.service_token = token
        print(f"rig-daq serve: simulator token {token}  (export RIG_DAQ_TOKEN={token})", flush=True)
    warnings = [] if cert is not None or loopback(host) else [
        f"serving plain HTTP on {host}, beyond this machine: tokens cross the network readable; give --tls-cert "
        "and --tls-key"]
    for warning in warnings:
        print(f"rig-daq serve: warning: {warning}", flush=True)
    manager = RunManager(config, data_dir, sim=args.sim, speed=args.speed if args.sim else None,
                         config_path=None if args.config is None else str(args.config), plant=args.plant)
    for run in manager.interrupted:
        print(f"rig-daq serve: run {run.id} was interrupted; marked so", flush=True)
    rig = f"simulator ({args.plant} plant) at {args.speed:g}× real time" if args.sim else "lab rig"
    scheme = "https" if cert is not None else "http"
    print(f"rig-daq serve: {scheme}://{host}:{port} ({rig}), runs in {data_dir}, users in {users_file}", flush=True)
    if args.sim and directory.service_token:   # the fragment stays in the browser: never in the server's logs
        print(f"rig-daq serve: dashboard {scheme}://{host}:{port}/#token={directory.service_token}", flush=True)
    else:
        print(f"rig-daq serve: dashboard {scheme}://{host}:{port}/ (sign in with your token)", flush=True)
    if not args.sim:   # the lab's service: its first fit is not slowed by numba (a demo's may be)
        _compile_fit_ahead()
    # The test runs in a worker process; the threads here (the worker's relay, the pool answering the
    # synchronous endpoints) hand the GIL to the event loop within 1 ms, so cheap answers stay quick.
    sys.setswitchinterval(0.001)
    # SIGTERM (systemctl stop) or Ctrl-C: the app's shutdown stops a running test safely first
    app = create_app(manager, directory, warnings, api_docs=args.api_docs)
    app.state.queries.warm()   # a query worker ready: the first Runs page does not wait for its imports
    # uvicorn ends a graceful shutdown by raising the signal again under the handler it found: SIGTERM's
    # default would end the process before any exit handler ran (the fork server's socket folder would stay
    # in /tmp: rig_daq.forks). Under Ctrl-C's handler, the process ends as after Ctrl-C (exit 0)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    uvicorn.run(app, host=host, port=port,
                log_level="warning", **proxy_options(service.proxies),
                timeout_graceful_shutdown=5,   # open streams must not hold the shutdown up
                ssl_certfile=None if cert is None else str(cert), ssl_keyfile=None if key is None else str(key))
    return 0


def _client(args: argparse.Namespace):
    import httpx

    token = os.environ.get("RIG_DAQ_TOKEN")
    if not token:
        raise ValueError("set RIG_DAQ_TOKEN to your token (rig-daq users add … made it, or the server's)")
    if args.ca is not None and not args.ca.is_file():
        raise ValueError(f"--ca {args.ca}: no such file")
    return httpx.Client(base_url=args.url, headers={"Authorization": f"Bearer {token}"}, timeout=ANSWER_TIMEOUT_S,
                        verify=_trust(args.ca))


@functools.cache
def _trust(ca: Path | None) -> ssl.SSLContext:
    """The TLS context of the command's calls, made once: httpx would make one for each call's client
    (~40 ms of CPU, loading a CA bundle), and `status` or `abort` makes two calls."""
    import httpx

    return ssl.create_default_context(cafile=str(ca)) if ca is not None else httpx.create_ssl_context()


def _ca_hint(args: argparse.Namespace, exc: Exception) -> str:
    """What to do when the server's certificate is not one this machine trusts."""
    if "CERTIFICATE_VERIFY_FAILED" not in str(exc) and "certificate verify failed" not in str(exc):
        return ""
    if args.ca is None:
        return ("; the server's certificate is signed by a CA this machine does not trust: give the lab's CA "
                "certificate with --ca FILE")
    return f"; the server's certificate is not signed by the CA in --ca {args.ca}, or names another host"


def _call(args: argparse.Namespace, method: str, path: str, read_s: float | None = None,
          **kwargs) -> dict | list | None:
    """The server's answer; ``read_s``: how long to wait for it once connected (ANSWER_TIMEOUT_S)."""
    import httpx

    read_s = ANSWER_TIMEOUT_S if read_s is None else read_s
    try:
        with _client(args) as client:
            response = client.request(method, path, timeout=httpx.Timeout(ANSWER_TIMEOUT_S, read=read_s), **kwargs)
    except httpx.ReadTimeout:
        raise OSError(f"the server at {args.url} did not answer {method} {path} within {read_s:g} s; "
                      "`rig-daq status` says whether it did what was asked") from None
    except httpx.HTTPError as exc:
        raise OSError(f"cannot reach the server at {args.url}: {exc}{_ca_hint(args, exc)}") from None
    if response.status_code >= 400:
        detail = response.json().get("detail", response.text) if response.headers.get("content-type", "").startswith(
            "application/json") else response.text
        print(f"{args.prog}: error: {response.status_code}: {detail}", file=sys.stderr)
        raise SystemExit(2 if response.status_code in (401, 403, 404, 409, 422, 429) else 1)
    return response.json()


def _start(args: argparse.Namespace) -> int:
    if args.plan is None and (args.wheel is None or args.power is None):
        raise ValueError("give --wheel and --power, or --plan NAME for a test plan's next cell")
    body = {"wheel": args.wheel, "braking_power_w": args.power, "free_roll_h": args.free_roll_h,
            "braking_h": args.braking_h, "operator": args.operator, "notes": args.notes, "faults": args.fault,
            "allow_warm_start": args.allow_warm_start, "plan": args.plan, "specimen": args.specimen}
    created = _call(args, "POST", "/runs", json=body, read_s=START_TIMEOUT_S)
    if args.json:
        emit_json(created)
    else:
        print(f"started {created['id']}  {created['url']}")
        if created.get("expected"):
            print(f"{created['expected']['words']} (a model estimate, not a safety function)")
    return 0


def _status(args: argparse.Namespace) -> int:
    rig, runs = _call(args, "GET", "/rig"), _call(args, "GET", "/runs")
    if args.json:
        emit_json({"rig": rig, "runs": runs})
        return 0
    print(f"rig {rig['state']}, phase {rig['phase']}, run {rig['run_id'] or '—'}")
    if rig.get("prediction"):
        print(f"model estimate: {estimate_words(rig['prediction'])} (not a safety function)")
    if rig["readings"]:
        print(table([(k, v["value"], v["unit"], v["age_s"]) for k, v in rig["readings"].items()],
                    header=("reading", "value", "unit", "age s")))
    if runs:
        print(table([(r["id"], r.get("outcome"), r.get("abort_reason") or "") for r in runs[-10:]],
                    header=("run", "outcome", "reason")))
    return 0


def _active_id(args: argparse.Namespace) -> str:
    if args.run_id:
        return args.run_id
    rig = _call(args, "GET", "/rig")
    if rig["state"] != "running":
        raise ValueError("no test is running; name a run")
    return rig["run_id"]


def _abort(args: argparse.Namespace) -> int:
    meta = _call(args, "POST", f"/runs/{_active_id(args)}/abort")
    print(f"{meta['id']}: {'safe stop requested' if meta.get('abort_requested') else meta.get('outcome')}")
    return 0


def _watch(args: argparse.Namespace) -> int:
    import httpx

    from .progress import TestProgress

    run_id = _active_id(args)
    try:
        with _client(args) as client, client.stream("GET", f"/runs/{run_id}/stream", timeout=None) as response:
            if response.status_code != 200:
                print(f"{args.prog}: error: {response.status_code}", file=sys.stderr)
                return 2
            event, shown, progress = None, {}, None
            try:
                for line in response.iter_lines():
                    if line.startswith("event: "):
                        event = line[7:]
                    elif line.startswith("data: ") and event:
                        data = json.loads(line[6:])
                        if event == "run":
                            hours, defaults = data.get("durations_h") or {}, ProtocolConfig()
                            progress = TestProgress(hours.get("free_roll") or defaults.free_roll_h,
                                                    hours.get("braking") or defaults.braking_h)
                        elif event == "end":
                            if progress is not None:
                                progress.close()
                            print(f"{run_id}: {data['outcome']} {data.get('abort_reason') or ''}".rstrip())
                            return 0 if data["outcome"] == "completed" else 3
                        elif event == "prediction":
                            shown["prediction"] = data
                        else:
                            shown.update({k: v for k, v in data.items() if v is not None and k != "prediction"})
                            if event in ("plc", "phase") and progress is not None:
                                progress(shown)
            finally:
                if progress is not None:
                    progress.close()
    except httpx.HTTPError as exc:
        raise OSError(f"stream from {args.url} broke: {exc}{_ca_hint(args, exc)}") from None
    return 0

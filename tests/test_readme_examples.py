"""Every command in README's examples, run as a shell runs it, in README's order, in one folder (so
`runs/` holds what the examples before made): a README example that fails, or one this test does not
know, fails here. The rules, each said once below: a synopsis's optional `[…]` parts are left out; a
`run --sim` of the protocol's 8 h runs on short phases (the suite's one 8 h test is
tests/test_protocol.py), the client's `start` on 0.5 + 0.5 h, which the example's `abort` ends; a
placeholder (RUN_ID, FILE, SCHEDULER, /var/lib/rig-daq) is filled in; what needs the lab (the rig,
a machine of the cluster, the old rig's files) is named with the test that covers it instead. The
first example starts its simulator's processes as fresh interpreters, as from a user's shell; the
others fork theirs from the suite's zygote (plc_sim.zygote: the same processes, ~3 CPU-s a run less)."""

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from plc_sim.zygote import VARIABLE as ZYGOTE
from tests.conftest import ROOT, wait_for_health

pytestmark = pytest.mark.usefixtures("compiled_fit")   # README's analyze anneals: on the session's one compile

SHORT = " --free-roll-h 0.05 --braking-h 0.1"
ELSEWHERE = {   # README's line: why it is not run here, and what runs it
    "/usr/bin/python3 -m venv .venv && .venv/bin/pip install -e . && .venv/bin/rig-daq run --sim --wheel dual-steel "
    "--power 2500 --out runs": "the first set-up command: CI's image runs it; its 8 h test is tests/test_protocol.py's",
    "/usr/bin/python3 -m venv .venv && .venv/bin/pip install uv && .venv/bin/uv pip install --compile-bytecode "
    "-e '.[dev]' && .venv/bin/pytest -q -n 2 --dist worksteal --durations=30":
        "the second set-up command: .ci/run runs it, and with it this test",
    'rig-daq run --config rig.toml --wheel dual-steel --power 2500 --out D:/tests --operator "T. Ndlovu"':
        "the lab's rig (tests/test_check.py runs --config against the standalone simulator)",
    'rig-daq import --wheel dual-steel --braking-power 2500 --plc "test 7/PLC log.csv" --thermocouples "test '
    '7/thermocouples.lvm" --camera "test 7/FLIR/" --map legacy.toml --operator "T. Ndlovu" --out runs '
    "[--offset camera=12.5] [--ambient 24] [--json]":
        "the old rig's files (tests/legacy imports files written in those formats)",
    "rig-daq import … --rig old-rig --store lab-store": "the old rig's files (tests/legacy)",
    "rig-daq serve --config rig.toml --users /var/lib/rig-daq/users.json":
        "the lab's rig (tests/service/test_access.py serves with a users file)",
    ".venv/bin/python -m plc_sim --speed 60 --camera-size 160x120 --export-dir sim-camera --can-interface socketcand "
    "--can-channel 29536 --rig-toml sim-rig.toml": "socketcand between two machines (tests/test_check.py runs the "
                                                   "standalone simulator with a virtual CAN)",
}
EXIT = {"rig-daq run --sim --wheel dual-steel --power 2500 --out runs --free-roll-h 0.1 --braking-h 0.3 --fault "
        "plc-drop@braking+1m": 3}   # aborted by its drill, as README says
IN_THE_BACKGROUND = ("rig-daq serve --sim --speed 60 --data-dir runs", ".venv/bin/python -m aiosmtpd -n -l "
                     "127.0.0.1:8025", "dask scheduler --port 8786", "dask worker tcp://SCHEDULER:8786 --nthreads 1")


def examples() -> list[tuple[str, str]]:
    """(section, command) for every line of README's bash blocks: continuations joined, comments off."""
    found, section, block = [], "", None
    for raw in (ROOT / "README.md").read_text().splitlines():
        if raw.startswith("```bash"):
            block = []
        elif block is not None and raw.startswith("```"):
            for line in "\n".join(block).replace("\\\n", " ").splitlines():
                line = re.sub(r" {2,}", " ", re.sub(r"\s{2,}#\s.*$", "", line)).strip()
                if line:
                    found.append((section, line))
            block = None
        elif block is not None:
            block.append(raw)
        elif raw.startswith("#"):
            section = raw.lstrip("# ")
    return found


def as_run(command: str, run_id: str | None, scheduler: str) -> str:
    """The command as this test runs it, by the rules above."""
    command = re.sub(r" \[--[^\]]*\]", "", command)   # a synopsis: its options left out
    if re.search(r"rig-daq run --sim ", command) and "--plan" not in command and "--braking-h" not in command:
        command += SHORT
    if command.startswith("rig-daq start "):   # long enough to be watched and aborted, however slow the machine
        command += " --free-roll-h 0.5 --braking-h 0.5"
    command = command.replace("/var/lib/rig-daq/", "var/").replace("--csv FILE", "--csv model.csv")
    command = command.replace("tcp://SCHEDULER:8786", scheduler).replace("--solutions 100", "--solutions 1")
    return command.replace("RUN_ID", run_id) if run_id else command


@pytest.mark.long(cores=1.1)   # CPU-s / wall s, serially (bench/suite_cpu.py)
def test_every_readme_example_runs_as_written(tmp_path):
    listed = examples()
    commands = [c for _, c in listed]
    assert len(commands) >= 40, commands
    assert not set(ELSEWHERE) - set(commands), set(ELSEWHERE) - set(commands)   # no stale reason
    first = next(c for c in commands if c not in ELSEWHERE)
    assert first.startswith("rig-daq run --sim "), first   # the one whose simulator starts as from a user's shell
    (tmp_path / ".venv").symlink_to(sys.prefix)                       # the set-up command's venv
    (tmp_path / "var").mkdir()
    env = {**os.environ, "PATH": f"{Path(sys.prefix) / 'bin'}{os.pathsep}{os.environ['PATH']}"}
    env.pop("RIG_DAQ_TOKEN", None)
    shell = {k: v for k, v in env.items() if k != ZYGOTE}   # a user's shell: no zygote
    background: list[subprocess.Popen] = []
    scheduler, ran = "tcp://127.0.0.1:8786", []
    try:
        for section, command in listed:
            if command in ELSEWHERE:
                continue
            runs = sorted(p.name for p in (tmp_path / "runs").glob("*/run.json")) if (tmp_path / "runs").is_dir() \
                else []
            run_id = sorted((tmp_path / "runs").glob("2*"))[-1].name if runs else None
            line = as_run(command, run_id, scheduler)
            if command in IN_THE_BACKGROUND:                          # another terminal
                log = tmp_path / f"background-{len(background)}.log"
                background.append(start(line, tmp_path, env, log))
                if "serve" in command:
                    env["RIG_DAQ_TOKEN"] = token_of(log, background[-1])
                    wait_for_health("http://127.0.0.1:8000", background[-1])
                elif "worker" not in command:                          # a client waits for its workers
                    wait_for_port(8025 if "aiosmtpd" in command else 8786)
                ran.append(line)
                continue
            if command.startswith("export RIG_DAQ_TOKEN="):
                ran.append(command)                                    # done with the service's own token above
                continue
            if command == "rig-daq watch":                              # a second terminal: until the abort ends it
                watched = tmp_path / "watch.log"
                watch = start(line, tmp_path, env, watched)
                deadline = time.monotonic() + 120   # a second terminal watching before this one goes on
                while not watched.read_text() and watch.poll() is None and time.monotonic() < deadline:
                    time.sleep(0.1)
                assert watched.read_text() and watch.poll() is None, watched.read_text()
                ran.append(line)
                continue
            done = subprocess.run(line, shell=True, executable="/bin/bash", cwd=tmp_path,
                                  env=env if ran else shell, capture_output=True, text=True, timeout=600)
            assert done.returncode == EXIT.get(command, 0), \
                f"{section}: {line}\n{done.stdout[-2000:]}\n{done.stderr[-3000:]}"
            ran.append(line)
            if command == "rig-daq abort":
                watch.wait(timeout=120)
                out = watched.read_text()
                assert watch.returncode == 3 and "aborted" in out, out          # the watched test stopped
            if command == "rig-daq model simulate --wheel dual-steel --power 2500 --hours 4 [--initial B,S,R,T] " \
                          "[--step 30] --csv FILE [--plot FILE.png]":
                assert (tmp_path / "model.csv").stat().st_size > 0
    finally:
        for process in background:
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout=60)
            except subprocess.TimeoutExpired:
                process.kill()
    assert len(ran) == len(commands) - len(ELSEWHERE)
    assert (tmp_path / "runs" / "plans" / "night-1.report" / "report.md").is_file()   # the plan's fit, at its end


def start(line: str, cwd: Path, env: dict, log: Path) -> subprocess.Popen:
    """A command left running, its output in ``log`` (a pipe nobody reads would fill and stop it)."""
    with log.open("w") as out:
        return subprocess.Popen(line, shell=True, executable="/bin/bash", cwd=cwd, env=env, text=True, stdout=out,
                                stderr=subprocess.STDOUT)


def token_of(log: Path, server: subprocess.Popen, timeout_s: float = 60.0) -> str:
    deadline = time.monotonic() + timeout_s
    while not (found := re.search(r"simulator token (\S+)", log.read_text())):
        assert server.poll() is None and time.monotonic() < deadline, log.read_text()
        time.sleep(0.1)
    return found.group(1)


def wait_for_port(port: int, timeout_s: float = 60.0) -> None:
    import socket

    deadline = time.monotonic() + timeout_s
    while True:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        assert time.monotonic() < deadline, f"nothing listens on {port}"
        time.sleep(0.1)

"""The simulator's processes forked from a zygote (plc_sim.zygote), and started as fresh interpreters
where no zygote answers: the same rig either way; a zygote forks nothing else and ends with its owner."""

import json
import os
import resource
import select
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

import pytest

from plc_sim import zygote
from plc_sim.child import SimulatorGone
from plc_sim.zygote import VARIABLE, ZygoteRefused
from rig_daq.rig.simulated import simulated_rig


def _parent(pid: int) -> int:
    return int(open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[1])


def _lockstep_seconds(io, seconds: int) -> dict:
    io.plc.write_setpoints(axle_force_n=20000.0)
    io.plc.write_commands(load_on=True)
    for _ in range(seconds):
        for _ in range(10):
            io.clock.sleep(0.1)
        io.plc.beat()
    return io.plc.read_measurements()


def test_the_processes_are_the_zygotes_children_in_a_session_of_their_own_and_run_the_rig(simulator_zygote):
    assert os.environ[VARIABLE] == simulator_zygote.socket_path
    with simulated_rig(wheel="dual-steel", process=True) as io:
        pids = io.simulator.pids()
        for pid in pids.values():
            assert _parent(pid) == simulator_zygote.process.pid
            assert os.getsid(pid) == pid                        # Ctrl-C in the test's terminal misses them
        assert _lockstep_seconds(io, 5)["scan_count"] == 50     # DB12 of exactly second 5, over snap7
        assert io.simulator.snapshot()["axle_force_n"] > 1000   # the write went through the servers' process
    assert not any(os.path.exists(f"/proc/{pid}") for pid in pids.values())   # ended and reaped: no zombies


def test_a_forked_process_has_the_askers_priority(simulator_zygote):
    got = {}

    def nicer_asker() -> None:   # a thread's own niceness (Linux): the rest of this worker keeps its own
        os.setpriority(os.PRIO_PROCESS, 0, os.getpriority(os.PRIO_PROCESS, 0) + 3)
        with simulated_rig(wheel="dual-steel", process=True) as io:
            got.update({pid: os.getpriority(os.PRIO_PROCESS, pid) for pid in io.simulator.pids().values()})
            got["asker"] = os.getpriority(os.PRIO_PROCESS, 0)

    thread = threading.Thread(target=nicer_asker)
    thread.start()
    thread.join(timeout=60)
    asker = got.pop("asker")
    assert asker == os.getpriority(os.PRIO_PROCESS, 0) + 3 and set(got.values()) == {asker}, got


def test_a_forked_process_has_the_askers_umask_and_policy_and_takes_ctrl_c_as_a_fresh_interpreter(simulator_zygote):
    """An asker with umask 077 that runs as a batch job, as the service's worker does (a process of its
    own: a umask is the whole process's)."""
    script = ("import os, json; os.umask(0o077); os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))\n"
              "from rig_daq.rig.simulated import simulated_rig\n"
              "with simulated_rig(wheel='dual-steel', process=True) as io:\n"
              "    print(json.dumps([(open(f'/proc/{p}/status').read(), os.sched_getscheduler(p))\n"
              "                      for p in io.simulator.pids().values()]))")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    for status, policy in json.loads(done.stdout.splitlines()[-1]):
        assert policy == os.SCHED_BATCH
        fields = dict(line.split(":\t", 1) for line in status.splitlines() if ":\t" in line)
        assert int(fields["PPid"]) == simulator_zygote.process.pid
        assert fields["Umask"].strip() == "0077"
        assert not int(fields["SigIgn"], 16) & (1 << (signal.SIGINT - 1))   # SIGINT not ignored


def test_a_forked_process_is_watched_past_descriptor_1024(simulator_zygote):
    """A pytest worker or a service holds many descriptors: a pidfd numbered past select()'s 1024."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if hard != resource.RLIM_INFINITY and hard < 1200:
        pytest.skip(f"this machine allows {hard} descriptors a process")
    resource.setrlimit(resource.RLIMIT_NOFILE, (max(soft, 1200), hard))
    held = []
    try:
        while not held or held[-1] < 1100:
            held.append(os.open(os.devnull, os.O_RDONLY))
        with simulated_rig(wheel="dual-steel", process=True) as io:
            assert io.simulator.alive() and _lockstep_seconds(io, 1)["scan_count"] == 10
            os.kill(io.simulator.pids()["scan loop"], signal.SIGKILL)
            with pytest.raises(SimulatorGone):
                for _ in range(100):
                    io.clock.sleep(1.0)
    finally:
        for fd in held:
            os.close(fd)
        resource.setrlimit(resource.RLIMIT_NOFILE, (soft, hard))


def test_without_a_zygote_answering_they_start_as_fresh_interpreters(monkeypatch, tmp_path):
    monkeypatch.setenv(VARIABLE, str(tmp_path / "no-such.sock"))   # a stale variable: nothing listens there
    with simulated_rig(wheel="dual-steel", process=True) as io:
        assert {_parent(pid) for pid in io.simulator.pids().values()} == {os.getpid()}
        assert _lockstep_seconds(io, 2)["scan_count"] == 20


def test_a_zygote_forks_only_the_simulators_processes(simulator_zygote, tmp_path):
    ours, theirs = socket.socketpair()
    try:
        with pytest.raises(ZygoteRefused, match="forks only plc_sim.scan_loop, plc_sim.servers"):
            zygote.fork(simulator_zygote.socket_path, "os", theirs.fileno(), tmp_path / "memory")
        theirs.close()
        assert ours.recv(1) == b""          # no process holds the connection given: none was forked
    finally:
        ours.close()
    assert simulator_zygote.process.poll() is None                 # and the zygote serves on


def test_a_zygote_ends_with_its_owner(tmp_path):
    owner = subprocess.Popen([sys.executable, "-c", (
        "import pathlib, sys; from plc_sim.zygote import Zygote; "
        f"z = Zygote(pathlib.Path({str(tmp_path)!r})); print(z.process.pid, flush=True); sys.stdin.read()")],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    zygote_pid = int(owner.stdout.readline())
    pidfd = os.pidfd_open(zygote_pid)
    try:
        owner.kill()                                    # no close(): only its end of the pipe goes
        owner.wait(timeout=10)
        assert select.select([pidfd], [], [], 30)[0], "the zygote outlived its owner by 30 s"
    finally:
        os.close(pidfd)
    assert not (tmp_path / "zygote.sock").exists()


def test_a_zygote_forks_for_no_other_login(simulator_zygote):
    """Its folder is this login's only, and an asker of another user id that reaches the socket all the
    same (its folder opened on purpose, under /tmp) gets no fork, by the zygote's own check."""
    assert oct(os.stat(os.path.dirname(simulator_zygote.socket_path)).st_mode & 0o777) == "0o700"
    if os.geteuid() != 0:
        pytest.skip("asking as another user needs root (CI runs as root)")
    folder = Path(tempfile.mkdtemp(prefix="rig-daq-zygote-test-"))   # under /tmp, which anyone may cross
    own = zygote.Zygote(folder)
    try:
        folder.chmod(0o711)
        os.chmod(own.socket_path, 0o777)   # so "nobody" reaches the zygote itself
        code = ("import os, sys, socket; from plc_sim import zygote; os.setuid(65534); a, b = socket.socketpair()\n"
                "try:\n    zygote.fork(sys.argv[1], 'plc_sim.servers', b.fileno(), '/tmp/m')\n"
                "except zygote.ZygoteRefused as e:\n    print('refused:', e)")
        done = subprocess.run([sys.executable, "-c", code, own.socket_path], capture_output=True, text=True,
                              timeout=60, cwd="/")
    finally:
        own.close()
        shutil.rmtree(folder, ignore_errors=True)
    assert done.stdout.strip() == "refused: PermissionError: forks only for user 0, not 65534", done

"""Shared fixtures: free loopback ports, the simulator's servers, small disks; the skip policy."""

import contextlib
import fcntl
import os
import shutil
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

from plc_sim.harness import free_port

ROOT = Path(__file__).resolve().parents[1]


def rig_daq(*args: object, timeout: float = 300, env: dict | None = None) -> subprocess.CompletedProcess:
    """`rig-daq ARGS…` in a process of its own, as a shell runs it: for what only a process shows (its
    exit on a signal, a whole test's run, what it imports, the environment it reads)."""
    return subprocess.run([sys.executable, "-m", "rig_daq", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT, env=env)


@pytest.fixture
def cli(capsys, monkeypatch):
    """`rig-daq ARGS…` in this process, without two seconds of interpreter start a call: the command's
    own paths and messages (exit code, stdout and stderr as a CompletedProcess). The token variable
    of the shell running the tests is not the command's."""
    from rig_daq.cli.main import main

    monkeypatch.delenv("RIG_DAQ_TOKEN", raising=False)

    def call(*args: object) -> subprocess.CompletedProcess:
        argv = [str(a) for a in args]
        try:
            code = main(argv)
        except SystemExit as exc:   # argparse's usage errors
            code = int(exc.code or 0)
        out, err = capsys.readouterr()
        return subprocess.CompletedProcess(argv, code, out, err)

    return call


@contextlib.contextmanager
def made_once(tmp_path_factory: pytest.TempPathFactory, name: str):
    """A folder every xdist worker of this session shares: yields (folder, whether it is still to be
    made); the first worker makes it under the lock while the others wait, then all read it. Tests
    must only read it."""
    root = tmp_path_factory.getbasetemp().parent   # the session's, above each worker's own
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        folder, done = root / name, root / f"{name}.done"
        if not done.exists():
            shutil.rmtree(folder, ignore_errors=True)   # a worker that died half-way
            folder.mkdir()
        yield folder, not done.exists()
        done.touch()


def unavailable(what: str) -> None:
    """One skip policy: a test that needs what this machine lacks skips here, and fails under CI
    (CI=true), where .ci/run provides everything the tests need."""
    if os.environ.get("CI") == "true":
        pytest.fail(f"{what}: under CI (CI=true) nothing skips, and .ci/run provides it")
    pytest.skip(what)


@pytest.fixture
def small_disk(tmp_path):
    """Yields ``mount(size_mb, inodes=None)``: a tmpfs of that size at a fresh folder (root only)."""
    mounted = []

    def mount(size_mb: float, inodes: int | None = None):
        if os.geteuid() != 0:
            unavailable("mounting a small tmpfs needs root (CI runs as root)")
        path = tmp_path / f"disk-{uuid.uuid4().hex[:6]}"
        path.mkdir()
        options = f"size={int(size_mb * 1024)}k" + (f",nr_inodes={inodes}" if inodes else "")
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)],
                              capture_output=True, text=True)
        if done.returncode != 0:
            unavailable(f"cannot mount a tmpfs here: {done.stderr.strip()}")
        mounted.append(path)
        return path

    yield mount
    for path in mounted:
        subprocess.run(["umount", "-l", str(path)], check=False)


@pytest.fixture
def port() -> int:
    return free_port()


class StepClock:
    """Our Clock protocol (drivers.clock), advanced by hand."""

    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def sleep(self, dt_s: float) -> None:
        self.t += dt_s


def standalone_rig_toml(path, s7, modbus, can_port, export_dir, plc="", can="", tail=""):
    """A rig.toml pointing the drivers at `python -m plc_sim` (160×120 camera, socketcand CAN), as
    its --rig-toml writes it; ``plc`` and ``can`` add lines to those sections, ``tail`` whole sections."""
    from drivers.config import CameraConfig
    from plc_sim.rig import scaled_camera
    from plc_sim.rig_toml import rig_toml

    cam = scaled_camera(CameraConfig(export_dir=str(export_dir)), 160, 120)
    path.write_text(rig_toml("127.0.0.1", s7, modbus, can_port, cam, plc, can, tail))
    return path

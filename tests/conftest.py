"""Shared fixtures: free loopback ports, the simulator's servers, small disks; the skip policy."""

import contextlib
import fcntl
import functools
import io
import json
import os
import re
import shutil
import ssl
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path
from typing import NamedTuple

import pytest

from plc_sim.harness import free_port

ROOT = Path(__file__).resolve().parents[1]
# a plan's fit runs at nice 10 (rig_daq/plan/finish.py): beside the suite's two busy workers it gets about a
# tenth of a core (the plan page once waited 120 s in vain), so a wait for it is long; it ends with the fit
FIT_WAIT_S = 600.0
SESSION_COMPILE = "RIG_DAQ_TESTS_SESSION_COMPILE"   # a file: what the session's start said compiling the fit's cost


def pytest_configure(config: pytest.Config) -> None:
    """The suite keeps its bytecode where PYTHONDONTWRITEBYTECODE is set (this machine and CI set it):
    before xdist starts its workers, so they and every process a test starts inherit it. pytest's
    rewritten test modules are then written once, by the process that collects first, and read by the
    others (8.2 → 5.6–6.1 CPU-s a worker's collection); our packages' `.pyc` once, not in each of the
    suite's ~150 interpreters (~0.25 CPU-s each). They land in the clone's `__pycache__` folders, which
    git ignores; site-packages was compiled at install (`--compile-bytecode`)."""
    os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
    sys.dont_write_bytecode = False


def pytest_sessionstart(session: pytest.Session) -> None:
    """Once, before any pytest worker starts: the compiled annealing cost built (or found) in the
    package's cache, in the background, so the tests' processes and Dask workers load it rather than
    several compiling it at once on a fresh clone (tests/test_compiled_fit.py compiles in a cache of its
    own). The tests that anneal wait for it (`compiled_fit`); the others start at once: on a clean clone
    the compile is ~30 s of one core, which the suite's first tests no longer wait for."""
    if hasattr(session.config, "workerinput"):
        return
    said = Path(tempfile.mkdtemp(prefix="rig-daq-tests-compile-")) / "said.json"
    os.environ[SESSION_COMPILE] = str(said)   # the workers inherit it
    compiling = subprocess.Popen([sys.executable, "-m", "rig_daq.analysis.fastcost"], stdin=subprocess.DEVNULL,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=ROOT)

    def said_when_done() -> None:
        _, err = compiling.communicate(timeout=900)
        part = said.with_suffix(".part")
        part.write_text(json.dumps({"returncode": compiling.returncode, "stderr": err}))
        os.replace(part, said)   # whole or not there

    threading.Thread(target=said_when_done, name="session-compile", daemon=True).start()


def pytest_sessionfinish(session: pytest.Session) -> None:
    said = os.environ.get(SESSION_COMPILE)
    if said and not hasattr(session.config, "workerinput") and Path(said).exists():   # else it goes on, to its end
        shutil.rmtree(Path(said).parent, ignore_errors=True)


@pytest.fixture(scope="session")
def compiled_fit() -> str:
    """For the tests that anneal (in their process, a CLI's or a Dask worker's): waits for the session
    start's compile of the fit's cost; what it said on stderr."""
    said = Path(os.environ[SESSION_COMPILE])
    deadline = time.monotonic() + 900
    while not said.exists():   # written whole once the compile has ended
        assert time.monotonic() < deadline, "the session's compile of the fit's cost did not end in 900 s"
        time.sleep(0.1)
    done = json.loads(said.read_text())
    if done["returncode"] != 0:
        pytest.fail(f"the annealing cost did not compile: {done['stderr'][-2000:]}")
    return done["stderr"]


@pytest.fixture(scope="session", autouse=True)
def simulator_zygote(tmp_path_factory: pytest.TempPathFactory):
    """One zygote per pytest worker (plc_sim.zygote): every simulated test this worker runs, in its
    process or in a `rig-daq` it starts, forks its simulator's two processes from it rather than
    importing them anew (~2 s of CPU a test). README's examples run without it, as a user's shell does."""
    from plc_sim.zygote import VARIABLE, Zygote

    zygote = Zygote(tmp_path_factory.mktemp("zygote"))
    os.environ[VARIABLE] = zygote.socket_path
    yield zygote
    del os.environ[VARIABLE]
    zygote.close()


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The order the workers start in. xdist's worksteal gives each worker one consecutive part of this
    list (the first part to one, the rest to the other), then lets a worker that ran out take half of
    what the other has left. The first part starts with the ``long`` tests, which use more than one core
    (a simulator's processes beside the service, a cluster's workers), the busiest first (``cores``: the
    cores it keeps busy, its CPU-s over its wall time run alone); the second starts with the
    ``waits`` tests, which wait in real time with their core idle (a standalone simulator at ×60, a PLC
    that does not answer), so that each runs beside a long one and that core is used. Before, both
    kinds were in the first part, one after the other, beside short tests on the other worker (busy CPU
    there: 43–80 % of the two cores). A test that is both (the reaction test, timed on the wire) comes
    last of the long ones, beside short tests, as it did. Each worker starts a long test while the other
    has short tests left to share, so the run does not end with one worker waiting on a long test."""
    def has(item: pytest.Item, name: str) -> bool:
        return item.get_closest_marker(name) is not None

    def cores(item: pytest.Item) -> float:   # the busiest long tests first, beside the waits
        return -item.get_closest_marker("long").kwargs.get("cores", 1.0)

    first = sorted((i for i in items if has(i, "long") and not has(i, "waits")), key=cores) + \
        [i for i in items if has(i, "long") and has(i, "waits")]
    waits = [i for i in items if has(i, "waits") and not has(i, "long")]
    short = [i for i in items if not has(i, "long") and not has(i, "waits")]
    workers = getattr(config, "workerinput", {}).get("workercount", 1)   # (a worker's own dist option is "no")
    if workers < 2:
        items[:] = first + waits + short
        return
    at = len(items) // workers   # where the second worker's part begins (xdist.scheduler.worksteal)
    fill = max(0, at - len(first))
    items[:] = first + short[:fill] + waits + short[fill:]


def rig_daq(*args: object, timeout: float = 300, env: dict | None = None) -> subprocess.CompletedProcess:
    """`rig-daq ARGS…` in a process of its own, as a shell runs it: for what only a process shows (its
    exit on a signal, a whole test's run, what it imports, the environment it reads)."""
    return subprocess.run([sys.executable, "-m", "rig_daq", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT, env=env)


class Ran(NamedTuple):
    """What a command in this process gave: ``code, out, err = cli(…)`` or ``cli(…).returncode``."""

    returncode: int
    stdout: str
    stderr: str


def run_main(*args: object) -> Ran:
    """`rig-daq ARGS…` in this process, without two seconds of interpreter start a call: the command's
    own paths and messages, its output caught here (for fixtures wider than a test; a test takes `cli`)."""
    from rig_daq.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in args])
        except SystemExit as exc:   # argparse's usage errors
            code = int(exc.code or 0)
    return Ran(code, out.getvalue(), err.getvalue())


@pytest.fixture
def cli(monkeypatch):
    """`run_main` for a test. The token variable of the shell running the tests is not the command's."""
    monkeypatch.delenv("RIG_DAQ_TOKEN", raising=False)
    return run_main


@contextlib.contextmanager
def made_once(tmp_path_factory: pytest.TempPathFactory, name: str):
    """A folder every xdist worker of this session shares: yields (folder, whether it is still to be
    made); the first worker makes it under the lock while the others wait, then all read it. Tests
    must only read it."""
    root = tmp_path_factory.getbasetemp()   # the session's: above each xdist worker's own, else its own
    if "PYTEST_XDIST_WORKER" in os.environ:   # (without xdist, its parent is every session's: stale folders)
        root = root.parent
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        folder, done = root / name, root / f"{name}.done"
        if not done.exists():
            shutil.rmtree(folder, ignore_errors=True)   # a worker that died half-way
            folder.mkdir()
        yield folder, not done.exists()
        done.touch()


# -- short simulated tests, made once for every worker of the session --------------------------------
def sim_run(out: Path, rig: str, *extra: object, wheel: str = "single-aluminium", power: int = 4000,
            braking_h: float = 0.03) -> Path:
    """A short `rig-daq run --sim` test (in this process, a few seconds); its run folder."""
    done = run_main("run", "--sim", "--wheel", wheel, "--power", power, "--out", out, "--free-roll-h", 0.02,
                    "--braking-h", braking_h, "--rig", rig, "--json", "--quiet", *extra)
    assert done.returncode in (0, 3), done.stderr
    return out / json.loads(done.stdout)["id"]


def _shared_run(tmp_path_factory: pytest.TempPathFactory, name: str, *extra: object, **options: object) -> Path:
    with made_once(tmp_path_factory, f"run-{name}") as (data, to_make):
        if to_make:
            sim_run(data, "lab-a", *extra, **options)
    return next(p for p in data.iterdir() if (p / "run.json").is_file())


@pytest.fixture(scope="session")
def completed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short simulated test that completed (read only: every worker shares it): the export and
    schema tests' real run."""
    return _shared_run(tmp_path_factory, "completed", "--operator", "T. Ndlovu")


@pytest.fixture(scope="session")
def aborted(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Stopped by a brake limit lowered to 40 °C (reason given), a minute or so into braking."""
    folder = _shared_run(tmp_path_factory, "aborted", "--brake-limit", 40, braking_h=0.2)
    assert json.loads((folder / "run.json").read_text())["outcome"] == "aborted"
    return folder


CI_INSTALL = "RIG_DAQ_TESTS_CI_INSTALL"   # .ci/run's apt, beside the suite: a file with its exit code once it ends


def ci_installed(timeout_s: float = 900.0) -> None:
    """Until .ci/run's apt (Chromium, systemd) has ended, where it runs beside the Python install and the
    suite's first tests; a failed install fails the test that needs it, with apt's words."""
    done = os.environ.get(CI_INSTALL)
    if not done:
        return
    deadline = time.monotonic() + timeout_s
    while not os.path.exists(done):
        assert time.monotonic() < deadline, f".ci/run's apt did not end within {timeout_s:g} s"
        time.sleep(0.2)
    if (rc := Path(done).read_text().strip()) != "0":
        pytest.fail(f".ci/run's apt-get failed ({rc}):\n{(Path(done).parent / 'log').read_text()[-3000:]}")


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


# -- a Dask cluster on loopback, started with distributed's own command line ---------------------
def dask_cli(*args):
    """`dask scheduler|worker …` as a campaign's local cluster runs (quiet_cluster_env: little idle CPU)."""
    from rig_daq.analysis.campaign import quiet_cluster_env

    exe = str(Path(sys.executable).with_name("dask"))
    return subprocess.Popen([exe, *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env={**os.environ, **quiet_cluster_env()})


@contextlib.contextmanager
def dask_cluster():
    """`dask scheduler` and two `dask worker` processes on 127.0.0.1."""
    from distributed import Client

    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    scheduler = dask_cli("scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard")
    # --no-nanny: the process the test kills is the worker itself, not a nanny that would restart it
    workers = [dask_cli("worker", address, "--no-nanny", "--nthreads", "1", "--no-dashboard", "--host",
                        "127.0.0.1") for _ in range(2)]
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                with Client(address, timeout=5) as client:
                    client.wait_for_workers(2, timeout=60)
                break
            except OSError:
                assert time.monotonic() < deadline, "the scheduler did not start"
                time.sleep(0.5)
        yield address, workers
    finally:   # the workers first (a worker left without its scheduler waits out its timeouts), then it
        for proc in (*workers, scheduler):
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


@pytest.fixture(scope="module")
def dask_scheduler():
    """One cluster for a module's campaigns (its workers load the cost once); a test that kills a worker
    starts a cluster of its own with dask_cluster(). Not the session's: the campaigns are long tests, run
    first, and an idle scheduler and two workers then took 2.7 % of a core for the rest of the session
    (about 45 CPU-s of a 30 min run), more than the 5 CPU-s of starting a cluster per module."""
    with dask_cluster() as (address, _):
        yield address


# -- the dashboard in a real browser (headless Chromium through Playwright) ------------------------
def chromium_path() -> str | None:
    ci_installed()
    return shutil.which("chromium") or shutil.which("chromium-browser")


def _need_browser() -> None:
    missing = "Chromium (apt-get install chromium)" if chromium_path() is None else None
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        missing = "Playwright for Python (pip install -e '.[dev]')"
    if missing is None:
        return
    unavailable(f"the browser tests need {missing}")


@pytest.fixture
def served(tmp_path):
    """`rig-daq serve --sim` in its own process (the page's tests); yields (base URL, the login link it printed)."""
    port = free_port()
    env = {k: v for k, v in os.environ.items() if k != "RIG_DAQ_TOKEN"}   # --sim makes a token and prints its link
    server = subprocess.Popen([sys.executable, "-m", "rig_daq", "serve", "--sim", "--speed", "150", "--port", str(port),
                               "--data-dir", str(tmp_path / "runs")], env=env, stdout=subprocess.PIPE, text=True)
    link = None
    try:
        for line in server.stdout:
            if found := re.search(r"dashboard (http://\S+/#token=\S+)", line):
                link = found.group(1)
                break
        assert link is not None, "serve --sim printed no dashboard link"
        base = f"http://127.0.0.1:{port}"
        wait_for_health(base, server)   # the link is printed as uvicorn starts, before it listens
        yield base, link
    finally:
        server.terminate()
        server.wait(timeout=60)


@functools.cache
def tls_context() -> ssl.SSLContext:
    """httpx's default TLS context (certifi's bundle), made once for the tests' clients: httpx makes one
    for each client it opens, 42 ms of CPU here (0.7 ms a client with this one), and the service tests
    open hundreds, each for a request or two over plain HTTP."""
    import httpx

    return httpx.create_ssl_context()


def wait_for_health(base: str, server: subprocess.Popen, timeout_s: float = 60.0) -> None:
    """Until the service at ``base`` answers /health (its process still alive): one client for the
    polls (a poll with a client of its own took 42 ms of CPU every 50 ms, beside the service starting)."""
    import httpx

    deadline = time.monotonic() + timeout_s
    with httpx.Client(timeout=2, verify=tls_context()) as client:
        while True:
            assert server.poll() is None, f"the service ended with {server.returncode}"
            try:
                if client.get(f"{base}/health").status_code == 200:
                    return
            except httpx.TransportError:
                pass
            assert time.monotonic() < deadline, f"{base} did not answer /health within {timeout_s:g} s"
            time.sleep(0.05)


@pytest.fixture(scope="session")
def chromium():
    """One headless Chromium for the pytest run; a test takes `browser`."""
    _need_browser()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        launched = p.chromium.launch(executable_path=chromium_path(), args=["--no-sandbox"])
        yield launched
        launched.close()


@pytest.fixture
def browser(chromium):
    """The session's Chromium for one test: the contexts it opens are closed at its end. Left open, a
    test's pages went on for the rest of the run, following streams and retrying a stopped service: the
    7 pages test_dashboard.py leaves kept Chromium at 9 % of a core while later tests ran."""
    yield chromium
    for context in chromium.contexts:   # this test's: the tests before it closed theirs
        context.close()


def watched(context):
    """A page, and the console errors and uncaught exceptions it reports."""
    page = context.new_page()
    problems = []
    page.on("console", lambda m: problems.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: problems.append(f"uncaught: {e}"))
    return page, problems


def open_run_page(page, run_id: str, outcome: str) -> str:
    """From the runs list (which must show ``outcome``) to the run's page; its summary text."""
    shown = page.evaluate("window.rigStats.runsShown")
    page.click("text=Runs")
    until(page, f"window.rigStats.runsShown > {shown}")   # this visit's list, not the rows of the last one
    page.wait_for_selector(f"#runs tr[data-run='{run_id}']")
    assert outcome in page.text_content("#runs tbody")
    page.click(f"#runs tr[data-run='{run_id}'] a")   # its stored row (not the one of a test still ending)
    page.wait_for_selector("#run-files a[data-file='run.json']")
    return page.text_content("#run-summary")


def shots_folder(tmp_path: Path) -> Path:
    """Where the tests' pictures go: tmp_path, or $RIG_DAQ_SHOTS (`RIG_DAQ_SHOTS=docs pytest …` makes
    README's pictures anew in docs/)."""
    folder = Path(os.environ.get("RIG_DAQ_SHOTS") or tmp_path)
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def screenshot(page, name: str, tmp_path: Path, what: str) -> Path:
    """The whole page as ``name`` in `shots_folder`."""
    path = shots_folder(tmp_path) / name
    page.screenshot(path=path, full_page=True)
    print(f"screenshot of {what}: {path}")
    return path


def until(page, expression: str, timeout_s: float = 30.0) -> None:
    """Until ``expression`` is true in the page. Polled from here with page.evaluate: Playwright's own
    wait_for_function compiles its predicate in the page, which the page's CSP (no 'unsafe-eval') refuses."""
    deadline = time.monotonic() + timeout_s
    while not page.evaluate(expression):
        assert time.monotonic() < deadline, f"not within {timeout_s:g} s: {expression}"
        page.wait_for_timeout(50)

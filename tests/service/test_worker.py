"""The service's tests run in a worker process (rig_daq.service.worker): what the service does
when that process dies under a test, and the items it relays."""

import json
import multiprocessing
import os
import signal
import subprocess
import sys
import threading
import time
from multiprocessing import forkserver
from pathlib import Path

import pytest

from plc_sim.zygote import VARIABLE as ZYGOTE
from rig_daq import forks
from rig_daq.config import RigConfig
from rig_daq.live import Broadcaster, encode, sse
from rig_daq.service.messages import OpenRig
from rig_daq.service.worker import Worker, as_batch_job

from .conftest import SHORT, read_stream


def wait_for(predicate, timeout_s, what):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def test_a_worker_that_dies_marks_its_run_interrupted_and_the_next_test_runs(api, live):
    run_id = api.post("/runs", json={**SHORT, "braking_h": 4}).json()["id"]
    wait_for(lambda: api.get("/rig").json()["phase"] == "braking", 60, "braking")
    worker, temp = live.manager._worker.process, Path(live.manager._worker.temp)
    wait_for(lambda: any(temp.glob("rig-daq-sim-*/IR_*.jpg")), 30, "the simulator's camera exports in its folder")
    events = []
    reader = threading.Thread(target=read_stream, args=(api, run_id), kwargs={"into": events}, daemon=True)
    reader.start()
    wait_for(lambda: len(events) > 3, 30, "the stream's live items")
    test = live.manager.test
    worker.send_signal(signal.SIGKILL)
    worker.wait(10)
    test.abort("operator")                               # too late: no error, nothing left to stop
    live.manager.wait(30)
    test.abort("operator")
    reader.join(30)
    assert events[-1][0] == "end" and events[-1][1]["outcome"] == "interrupted"   # the open stream ended
    assert not live.manager.active
    meta = json.loads((live.manager.data_dir / run_id / "run.json").read_text())
    assert meta["outcome"] == "interrupted"             # marked now, not at the service's next start
    assert not (live.manager.data_dir / run_id / "run.lock").exists()
    rig = api.get("/rig").json()
    assert rig["state"] == "idle" and "the test process ended" in rig["last_error"]
    assert not temp.exists()                             # what the killed worker kept in /tmp went with it
    # the simulator's processes went with the worker (EOF on their connections); a new worker runs the next test
    response = api.post("/runs", json=SHORT)
    assert response.status_code == 201, response.text
    live.manager.wait(120)
    assert api.get(f"/runs/{response.json()['id']}").json()["outcome"] == "completed"
    assert live.manager._worker.process.pid != worker.pid


def test_relayed_items_read_as_published_ones():
    """A batch from the worker (its items encoded together) reads, through a cursor, as the same
    items published one by one; a cursor cut mid-batch by its byte budget loses nothing."""
    items = [("thermocouples", {"t_s": t / 10, "shoe_c": 20 + t, "beam_c": float("nan")}) for t in range(50)]
    items += [("plc", {"t_s": 5.0, "speed_kmh": 40.0}), ("end", {"outcome": "completed"})]
    one_by_one, relayed = Broadcaster(keep=True), Broadcaster(keep=True)
    for kind, data in items:
        one_by_one.publish(kind, data)
    relayed.relay(b"".join(sse(k, d) for k, d in items[:30]), items[:30])
    cursor = relayed.subscribe()
    first = cursor.take(100)                   # one whole batch at least, however small the budget
    relayed.relay(b"".join(sse(k, d) for k, d in items[30:]), items[30:])
    assert not cursor.done
    rest = cursor.take(1 << 20)
    assert cursor.done and cursor.take(1 << 20) == b""
    expected = one_by_one.subscribe().take(1 << 20)
    assert first + rest == expected and expected.count(b"event: thermocouples\n") == 50
    sent = [json.loads(line[6:]) for line in expected.decode().splitlines() if line.startswith("data: ")]
    assert [d.get("beam_c", "absent") for d in sent[:50]] == [None] * 50   # NaN goes out as JSON null
    assert [d["shoe_c"] for d in sent[:50]] == [20 + t for t in range(50)]
    assert encode(relayed.history.view(10)) == encode(one_by_one.history.view(10))   # NaN == NaN as null


def _policies(pid):
    """The scheduling policy of every thread of ``pid`` and of the processes it started, by thread id
    and name (threads may share a name: each is its own entry)."""
    found = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        name = (task / "comm").read_text().strip()
        found[f"{pid}/{task.name} {name}"] = os.sched_getscheduler(int(task.name))
        for child in (task / "children").read_text().split():
            found.update(_policies(int(child)))
    return found


@pytest.mark.skipif(not hasattr(os, "sched_getscheduler"), reason="Linux's scheduling policies")
def test_a_simulated_test_faster_than_real_time_runs_as_a_batch_job_and_so_does_its_simulator(api, live,
                                                                                               simulator_zygote):
    """The simulator's two processes are the worker's children from a user's shell, the zygote's in the
    suite: those it forked since this test's start (a service of another test keeps its own)."""
    zygote = Path(f"/proc/{simulator_zygote.process.pid}/task")

    def forked() -> set[int]:
        return {int(c) for task in zygote.iterdir() for c in (task / "children").read_text().split()}

    before = forked()
    run_id = api.post("/runs", json={**SHORT, "braking_h": 4}).json()["id"]
    wait_for(lambda: api.get("/rig").json()["phase"] == "braking", 60, "braking")
    policies = _policies(live.manager._worker.process.pid)
    for child in forked() - before:
        policies.update(_policies(child))
    api.post(f"/runs/{run_id}/abort")
    live.manager.wait(60)
    assert len({entry.split("/")[0] for entry in policies}) == 3, policies   # the worker, the scan loop, the servers
    assert set(policies.values()) == {os.SCHED_BATCH}, policies
    assert os.sched_getscheduler(0) == os.SCHED_OTHER   # the service itself is not one
    assert api.get(f"/runs/{run_id}").json()["outcome"] == "aborted"


@pytest.mark.skipif(not hasattr(os, "sched_getscheduler"), reason="Linux's scheduling policies")
def test_the_lab_rig_and_a_simulator_at_real_time_pace_keep_the_normal_policy():
    assert not as_batch_job("lab", {"config_path": None})
    assert not as_batch_job("sim", {"speed": 1.0, "process": True})
    assert os.sched_getscheduler(0) == os.SCHED_OTHER   # asked here, and nothing changed
    worker = Worker(OpenRig("sim", RigConfig(), {"speed": 1.0, "process": True}))
    try:
        assert os.sched_getscheduler(worker.process.pid) == os.SCHED_OTHER
    finally:
        worker.close()


def _status(pid: int, field: str) -> str:
    return Path(f"/proc/{pid}/status").read_text().split(f"{field}:")[1].split()[0]


def test_the_test_process_is_forked_with_what_the_service_would_have_given_a_fresh_one(api, live, monkeypatch,
                                                                                         tmp_path):
    """Forked from the fork server (one thread, the worker's imports done), in a session of its own, with
    the service's umask, priority, cores and environment: a zygote variable that names no zygote, set in
    the service after the fork server started, makes its simulator's processes fresh interpreters, its own."""
    forks.context()
    forkserver.ensure_running()                                   # started before the variable is set
    monkeypatch.setenv(ZYGOTE, str(tmp_path / "no-zygote.sock"))
    old_umask = os.umask(0o027)
    try:
        run_id = api.post("/runs", json={**SHORT, "braking_h": 4}).json()["id"]
        wait_for(lambda: api.get("/rig").json()["phase"] == "braking", 60, "braking")
    finally:
        os.umask(old_umask)
    pid = live.manager._worker.process.pid
    server = int(_status(pid, "PPid"))
    children = [int(c) for task in Path(f"/proc/{pid}/task").iterdir() for c in (task / "children").read_text().split()]
    names = sorted(Path(f"/proc/{c}/cmdline").read_text().split("\0")[1:3] for c in children)   # python -m …
    api.post(f"/runs/{run_id}/abort")
    live.manager.wait(60)
    assert server != os.getpid() and len(list(Path(f"/proc/{server}/task").iterdir())) == 1
    assert os.getsid(pid) == pid                                   # Ctrl-C at the service's terminal misses it
    assert _status(pid, "Umask") == "0027"
    assert os.sched_getaffinity(pid) == os.sched_getaffinity(0)
    # the environment's stale zygote: fresh interpreters, not forked
    assert names == [["-m", "plc_sim.scan_loop"], ["-m", "plc_sim.servers"]], names
    assert api.get(f"/runs/{run_id}").json()["outcome"] == "aborted"


def test_without_a_fork_server_the_test_process_is_a_fresh_interpreter(monkeypatch):
    monkeypatch.setattr(multiprocessing, "get_all_start_methods", lambda: ["spawn"])   # as on Windows
    worker = Worker(OpenRig("sim", RigConfig(), {"speed": 1.0, "process": True}))     # answered Ready
    try:
        assert isinstance(worker.process, subprocess.Popen)
        assert worker.process.args[1:3] == ["-m", "rig_daq.service.worker"]
        assert int(_status(worker.process.pid, "PPid")) == os.getpid()
    finally:
        worker.close()


def test_a_temporary_folder_too_long_for_the_fork_servers_socket_starts_a_fresh_interpreter(tmp_path):
    """Python before 3.13.4 puts the fork server's socket under TMPDIR however long it is: past AF_UNIX's
    108 bytes every start was answered 503 "AF_UNIX path too long" (a suite's tmp_path under xdist once
    its session count reached 100). The test's process is then a fresh interpreter, and the log says why."""
    deep = tmp_path / ("t" * (forks.SUN_PATH_MAX - forks.LISTENER - len(str(tmp_path))))
    deep.mkdir()   # room for the socket's name, none for the folder multiprocessing makes around it
    code = ("from rig_daq.config import RigConfig; from rig_daq.service.messages import OpenRig; "
            "from rig_daq.service.worker import Worker; "
            "w = Worker(OpenRig('sim', RigConfig(), {'speed': 1.0, 'process': True})); "
            "print(type(w.process).__name__, w.process.args[1:3]); w.close()")
    done = subprocess.run([sys.executable, "-c", code], env={**os.environ, "TMPDIR": str(deep)}, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ["Popen", "['-m',", "'rig_daq.service.worker']"], done.stdout
    assert f"{deep}/pymp-" in done.stderr and "too long for the fork server's socket" in done.stderr, done.stderr
    assert list(deep.iterdir()) == []   # multiprocessing's folder removed at the process's exit


def test_a_service_that_exits_without_ending_its_worker_does_not_wait_for_it(tmp_path):
    """multiprocessing joins a process's children as it exits: a worker the service left running (a crash
    past its shutdown) is told first, by its connection's end, and ends as when the service is killed."""
    code = ("from rig_daq.config import RigConfig; from rig_daq.service.messages import OpenRig; "
            "from rig_daq.service.worker import Worker; "
            "w = Worker(OpenRig('sim', RigConfig(), {'speed': 1.0, 'process': True})); "
            "print(w.process.pid, w.temp, flush=True)")
    service = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, cwd=tmp_path)
    pid, temp = service.stdout.readline().split()
    worker = int(pid)
    assert service.wait(timeout=60) == 0
    wait_for(lambda: not Path(f"/proc/{worker}").exists() or _status(worker, "State") == "Z", 30, "the worker's end")
    assert not Path(temp).exists()   # the service's folder for it: the worker, left alone, removed it as it ended

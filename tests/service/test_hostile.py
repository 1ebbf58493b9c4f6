"""A signed-in user as a hostile one: a query that asks for the machine's memory, many heavy queries
at once while an operator aborts, a forged X-Forwarded-For, a query of the data folder's other files,
run ids and bodies that once gave 500. The rig and its abort never wait; nothing leaks a path."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rig_daq.config import RigConfig, StoreConfig
from rig_daq.service.exports import without_paths
from rig_daq.service.users import Directory, UsersFile

from .conftest import TOKEN, LiveServer


@pytest.fixture(scope="module")
def hostile(tmp_path_factory):
    """A service with an operator and a viewer, and a small query bound (2 at once, 1 a user; 512 MB each),
    shared by the module's probes (each leaves the rig idle; the lockout holds off wrong tokens only)."""
    tmp_path = tmp_path_factory.mktemp("hostile")
    users = UsersFile(tmp_path / "users.json")
    tokens = {role: users.add(f"{role}1", role) for role in ("viewer", "operator")}
    store = dataclasses.replace(StoreConfig(), query_workers=2, queries_per_user=1, query_timeout_s=20.0)
    config = dataclasses.replace(RigConfig(), store=store)
    # ×100: the flood's test runs on a few % of a core, not on both cores as fast as they go
    with LiveServer(tmp_path / "runs", speed=100.0, config=config, users=Directory(users.path, TOKEN)) as server:
        yield server, tokens


def test_a_query_asking_for_the_machines_memory_is_stopped_and_the_service_goes_on(hostile):
    server, tokens = hostile
    import resource

    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with server.client(tokens["viewer"]) as viewer:
        big = viewer.post("/catalog/sql", json={"sql": "SELECT repeat('x', 1000000) FROM range(100000)"})
        assert big.status_code in (400, 422), big.text
        assert "memory" in big.json()["detail"].lower() or "MB" in big.json()["detail"]
        wide = viewer.post("/catalog/sql", json={"sql": "SELECT repeat('x', 500) FROM range(100000)"})
        assert wide.status_code == 422 and "page it with LIMIT and OFFSET" in wide.json()["detail"], wide.text
        assert viewer.post("/catalog/sql", json={"sql": "SELECT 42"}).json()["rows"] == [[42]]
        spill = viewer.post("/catalog/sql", json={"sql": "SELECT current_setting('temp_directory')"}).json()
        assert "rig-daq-queries-" in spill["rows"][0][0]                        # set, not .tmp/ in the cwd
    grown_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert grown_mb < 200, f"the service grew {grown_mb:.0f} MB"               # the query's memory was elsewhere


# The viewer's flood from a process of its own, as from the viewer's machine: 45 threads in the test's
# process (the service's too) took its GIL from the server's event loop, which a real client never does.
FLOOD = """
import json, sys, threading, httpx
url, token, sql, n = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
statuses = []
def one():   # one query each: the bound is the claim, not how many run after it
    with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {token}"}, timeout=60.0) as viewer:
        statuses.append(viewer.post("/catalog/sql", json={"sql": sql}).status_code)
threads = [threading.Thread(target=one) for _ in range(n)]
for t in threads:
    t.start()
for t in threads:
    t.join()
print(json.dumps(statuses))
"""


def test_heavy_queries_never_hold_up_an_abort(hostile):
    server, tokens = hostile
    heavy = "SELECT sum(a.range * b.range) FROM range(30000) a, range(30000) b"
    with server.client(tokens["operator"]) as operator:
        run_id = operator.post("/runs", json={"wheel": "dual-steel", "braking_power_w": 2500, "free_roll_h": 4,
                                              "braking_h": 4}).json()["id"]
        flood = subprocess.Popen([sys.executable, "-c", FLOOD, server.url, tokens["viewer"], heavy, "45"],
                                 stdout=subprocess.PIPE, text=True)   # as the probe: 45–50 at once
        try:
            slots, end = server.app.state.queries.slots, time.monotonic() + 60
            while slots.running < 1 and time.monotonic() < end:   # the flood under way
                time.sleep(0.01)
            assert slots.running == 1   # one viewer: one query at once
            started = time.monotonic()
            abort = operator.post(f"/runs/{run_id}/abort")
            abort_s = time.monotonic() - started
            rig = operator.get("/rig")
            out, _ = flood.communicate(timeout=120)
        finally:
            if flood.poll() is None:
                flood.kill()
                flood.wait()
    statuses = json.loads(out)
    assert abort.status_code == 200 and abort.json()["abort_requested"] is True
    assert abort_s < 2.0, f"abort took {abort_s:.1f} s behind the queries"
    assert rig.status_code == 200
    # past the bound: refused, not queued
    assert len(statuses) == 45 and 429 in statuses and set(statuses) <= {200, 400, 429}, statuses
    server.manager.wait(120)


def test_a_forged_forwarded_for_is_not_believed(hostile):
    server, _ = hostile
    for n in range(10):   # a guesser naming a new address each time is still held off by its own
        with server.client(token="guess") as guesser:
            guesser.get("/rig", headers={"X-Forwarded-For": f"203.0.113.{n}"})
    with server.client(token="guess") as guesser:
        assert guesser.get("/rig", headers={"X-Forwarded-For": "203.0.113.99"}).status_code == 429
    audit = server.manager.data_dir / "audit.jsonl"
    with server.client() as admin:
        admin.post("/runs/no-such-run/abort", headers={"X-Forwarded-For": "198.51.100.7"})
    end = time.monotonic() + 10   # the audit line is written as the answer goes out: waited for
    while not (audit.exists() and "/abort" in audit.read_text()) and time.monotonic() < end:
        time.sleep(0.01)
    lines = [json.loads(line) for line in audit.read_text().splitlines()]
    assert lines[-1]["endpoint"].endswith("/abort") and lines[-1]["address"] == "127.0.0.1"


def test_sql_reads_the_stores_data_files_only(hostile):
    server, tokens = hostile
    data = server.manager.data_dir
    data.mkdir(parents=True, exist_ok=True)
    (data / "audit.jsonl").write_text('{"user": "someone"}\n')
    with server.client(tokens["viewer"]) as viewer:
        for sql in (f"SELECT * FROM read_text('{data}/audit.jsonl')", f"SELECT * FROM glob('{data}/*')",
                    f"SELECT * FROM read_json_auto('{data}/audit.jsonl')", "SELECT * FROM read_text('/etc/passwd')"):
            answer = viewer.post("/catalog/sql", json={"sql": sql})
            assert answer.status_code == 400, (sql, answer.text)
            assert "someone" not in answer.text


def test_inputs_that_once_gave_500(hostile):
    server, tokens = hostile
    with server.client(tokens["viewer"]) as viewer:
        long = "r" * 300
        for path in (f"/runs/{long}", f"/runs/{long}/export?format=csv-zip", f"/runs/{long}/files",
                     f"/runs/{long}/files/plc.csv", f"/runs/{long}/series", f"/runs/x/files/{'f' * 300}"):
            assert viewer.get(path).status_code == 404, path
        huge = viewer.get("/catalog/runs", params={"offset": 10**19})
        assert huge.status_code == 422 and str(server.manager.data_dir) not in huge.text
    with server.client(tokens["operator"]) as operator:
        surrogate = operator.post("/runs", content=b'{"wheel": "\\ud800", "braking_power_w": 2500}',
                                  headers={"Content-Type": "application/json"})
        assert surrogate.status_code == 422, surrogate.text
        bad = operator.post("/catalog/sql", json={"sql": "SELECT * FROM no_such_view"})
        assert bad.status_code == 400 and str(server.manager.data_dir) not in bad.text


def test_a_damaged_stored_run_costs_only_itself_and_health_says_so(tmp_path):
    """A run in the store whose Parquet file is broken: every query still answers (even SELECT 1), the
    run is left out and named in the answer's warnings, and /health counts it."""
    from tests.store.conftest import synthetic

    store = tmp_path / "store"
    store.mkdir()
    runs = synthetic(tmp_path / "elsewhere", 2, "R2", store=store, hours=0.2)
    broken = store / "rig=R2" / runs[0].name / "run.parquet"
    broken.write_bytes(broken.read_bytes()[:50])
    config = dataclasses.replace(RigConfig(), store=dataclasses.replace(StoreConfig(), root=str(store)))
    with LiveServer(tmp_path / "runs", speed=2000.0, config=config) as server, server.client() as client:
        assert client.post("/catalog/sql", json={"sql": "SELECT 1"}).json()["rows"] == [[1]]
        listed = client.get("/catalog/runs").json()
        assert [row[listed["columns"].index("run_id")] for row in listed["rows"]] == [runs[1].name]
        assert any(f"run {runs[0].name} left out" in w for w in listed["warnings"])
        assert str(store) not in json.dumps(listed["warnings"])                # the store by its name only
        health = client.get("/health").json()
        assert any("1 stored runs are left out" in w for w in health["warnings"])


def test_a_refusal_names_no_server_folder_and_keeps_every_other_word(tmp_path):
    """The data folder as `rig-daq serve --data-dir runs` gives it: "runs" the path, not the word in a
    route or another folder's name (once "POST /runs" came back as "POST /<runs>")."""
    said = ("no plan 'x' in runs; confirm the wheel (POST /runs {wheel}); see runs/a/run.json, "
            "/srv/runs-2 and dry-runs; and " + str(Path("runs").resolve()) + "/b.csv")
    assert without_paths(said, [Path("runs")]) == ("no plan 'x' in <runs>; confirm the wheel (POST /runs {wheel}); "
                                                   "see a/run.json, /srv/runs-2 and dry-runs; and b.csv")
    absolute = tmp_path / "runs"
    assert without_paths(f"no run in {absolute}, nor in {absolute}/x", [absolute]) == "no run in <runs>, nor in x"

"""Who may do what: named users and roles, the one table endpoint by endpoint, who did it (run.json,
events.csv, audit.jsonl), changes without a restart, failed sign-ins slowed, and bad users files."""

import json
import os
import threading
import time
from pathlib import Path

import pytest
from fastapi.routing import APIRoute

from rig_daq.config import RigConfig
from rig_daq.protocol import MANUAL_ABORT
from rig_daq.service import access
from rig_daq.service.app import create_app
from rig_daq.service.manager import RunManager
from rig_daq.service.users import ROLES, Directory, UsersFile

from .conftest import SHORT, TOKEN, LiveServer

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def people(tmp_path):
    """A users file with one user of each role; their tokens."""
    users = UsersFile(tmp_path / "users.json")
    return users, {role: users.add(f"{role}1", role) for role in ROLES}


@pytest.fixture
def served(tmp_path, people):
    users, tokens = people
    # ×100: a test runs while the users act (none here waits for one to end), on a few % of a core;
    # as fast as the machine goes, the rig took both cores for as long as each test lasted
    with LiveServer(tmp_path / "runs", speed=100.0, users=Directory(users.path, TOKEN)) as server:
        yield server, tokens


def call(client, method, path):
    """One call with a body each endpoint refuses before acting (nothing starts, nothing changes)."""
    body = {"sql": "SELECT 1"} if path == "/catalog/sql" else {} if method == "POST" else None
    return client.request(method, path, json=body)


def test_every_route_is_in_the_table_and_readme_prints_it(tmp_path):
    app = create_app(RunManager(RigConfig(), tmp_path / "runs", sim=False), TOKEN)
    # the app's own routes (FastAPI's /docs and /openapi.json are plain routes outside the check)
    routes = {(m, r.path) for r in app.routes if isinstance(r, APIRoute) for m in r.methods}
    assert routes == set(access.RULES), routes ^ set(access.RULES)
    assert access.markdown() in (ROOT / "README.md").read_text()


def test_every_endpoint_with_every_role_and_none(served):
    server, tokens = served
    concrete = {"{run_id}": "no-such-run", "{name:path}": "plc.csv", "{name}": "nobody"}
    for method, template, least, _ in access.ACCESS:
        path = template
        for key, value in concrete.items():
            path = path.replace(key, value)
        with server.client(token=None) as anonymous:
            status = call(anonymous, method, path).status_code
        assert status == 200 if least == access.OPEN else status == 401, (method, template, None, status)
        for role, token in tokens.items():
            with server.client(token=token) as client:
                status = call(client, method, path).status_code
            allowed = least == access.OPEN or ROLES.index(role) >= ROLES.index(least)
            assert (status == 403) == (not allowed) and status != 401, (method, template, role, status)


def test_a_viewer_cannot_start_but_may_abort_and_who_did_it_is_kept(served, tmp_path):
    server, tokens = served
    with server.client(token=tokens["viewer"]) as viewer, server.client(token=tokens["operator"]) as operator:
        refused = viewer.post("/runs", json=SHORT)
        assert refused.status_code == 403 and "needs operator" in refused.json()["detail"]
        run_id = operator.post("/runs", json={**SHORT, "free_roll_h": 2.0, "braking_h": 2.0}).json()["id"]
        assert viewer.post(f"/runs/{run_id}/abort").status_code == 200
        server.manager.wait(120)
        meta = viewer.get(f"/runs/{run_id}").json()
        events = viewer.get(f"/runs/{run_id}/files/events.csv").text
    assert meta["outcome"] == "aborted" and meta["abort_reason"] == MANUAL_ABORT
    assert meta["started_by"] == {"name": "operator1", "role": "operator"}
    assert meta["aborted_by"] == {"name": "viewer1", "role": "viewer"}
    assert meta["operator"] == "api"                                   # the person at the rig, as typed
    assert "started by operator1 (operator)" in events and "safe stop asked for by viewer1 (viewer)" in events
    audit = [json.loads(line) for line in (server.manager.data_dir / "audit.jsonl").read_text().splitlines()]
    [start] = [a for a in audit if a["endpoint"] == "POST /runs" and a["outcome"] == 201]
    assert start["user"] == "operator1" and start["role"] == "operator" and start["address"] == "127.0.0.1"
    assert any(a["user"] == "viewer1" and a["endpoint"] == "POST /runs" and a["outcome"] == 403 for a in audit)
    assert any(a["user"] == "viewer1" and a["endpoint"] == "POST /runs/{run_id}/abort" and a["outcome"] == 200
               for a in audit)


def test_a_removed_user_is_refused_and_its_stream_closed_within_5_s(served, people):
    server, tokens = served
    users, _ = people
    with server.client(token=tokens["operator"]) as operator:
        run_id = operator.post("/runs", json={**SHORT, "free_roll_h": 4.0, "braking_h": 4.0}).json()["id"]
    closed, flowing = {}, threading.Event()

    def watch():
        with server.client(token=tokens["viewer"]) as viewer, \
                viewer.stream("GET", f"/runs/{run_id}/stream", params={"since": "now"}, timeout=60) as response:
            assert response.status_code == 200
            for _ in response.iter_lines():
                flowing.set()
        closed["at"] = time.monotonic()

    watcher = threading.Thread(target=watch)
    watcher.start()
    assert flowing.wait(30), "the viewer's stream gave nothing"
    users.remove("viewer1")
    removed = time.monotonic()
    watcher.join(10)
    assert "at" in closed and closed["at"] - removed < 5.0, closed
    with server.client(token=tokens["viewer"]) as gone:
        assert gone.get("/rig").status_code == 401
    new = users.new_token("operator1")
    deadline = time.monotonic() + 5
    with server.client(token=tokens["operator"]) as old:
        while old.get("/rig").status_code != 401:
            assert time.monotonic() < deadline, "the old token still works 5 s after a new one was made"
            time.sleep(0.1)
    with server.client(token=new) as fresh:
        assert fresh.post(f"/runs/{run_id}/abort").status_code == 200
    server.manager.wait(60)


def test_failed_sign_ins_are_slowed_per_address(tmp_path):
    with LiveServer(tmp_path / "runs", speed=2000.0) as server:
        with server.client(token="wrong") as wrong:
            answers = [wrong.get("/rig").status_code for _ in range(11)]
        assert answers[:10] == [401] * 10 and answers[10] == 429
        with server.client(token="another-guess") as wrong:          # every wrong token from that address
            blocked = wrong.get("/rig")
        assert blocked.status_code == 429 and int(blocked.headers["Retry-After"]) > 50
        with server.client() as right:                              # the right one, from the same address:
            assert right.get("/rig").status_code == 200              # a valid user is never locked out
            run_id = right.post("/runs", json={"wheel": "dual-steel", "braking_power_w": 2500, "free_roll_h": 4,
                                               "braking_h": 4}).json()["id"]
            abort = right.post(f"/runs/{run_id}/abort")              # nor their abort
            assert abort.status_code == 200 and abort.json()["abort_requested"] is True
            server.manager.wait(120)
            assert right.get(f"/runs/{run_id}").json()["outcome"] == "aborted"
        with server.client(token=None) as anonymous:
            assert anonymous.get("/health").status_code == 200        # the open endpoints stay open


def test_the_users_commands_and_their_refusals(tmp_path, cli):
    users = tmp_path / "users.json"
    made = cli("users", "add", "t.ndlovu", "--role", "operator", "--file", str(users), "--json")
    assert made.returncode == 0, made.stderr
    token = json.loads(made.stdout)["token"]
    assert len(token) >= 43 and token not in users.read_text() and oct(users.stat().st_mode)[-3:] == "600"
    assert cli("users", "add", "t.ndlovu", "--role", "viewer", "--file", str(users)).stderr.count("exists") == 1
    bad_role = cli("users", "add", "x", "--role", "boss", "--file", str(users))
    assert bad_role.returncode == 2 and "invalid choice: 'boss'" in bad_role.stderr
    listed = json.loads(cli("users", "list", "--file", str(users), "--json").stdout)
    assert [(u["name"], u["role"]) for u in listed] == [("t.ndlovu", "operator")]
    again = json.loads(cli("users", "token", "t.ndlovu", "--file", str(users), "--json").stdout)["token"]
    assert again != token and Directory(users).who(token) is None and Directory(users).who(again).name == "t.ndlovu"
    assert "no user 'nobody'" in cli("users", "remove", "nobody", "--file", str(users)).stderr
    os.chmod(users, 0o644)
    served = cli("serve", "--sim", "--users", str(users), "--data-dir", str(tmp_path / "runs"))
    assert served.returncode == 2 and f"{users}: others may read it" in served.stderr
    os.chmod(users, 0o600)
    users.write_text("{not json")
    served = cli("serve", "--sim", "--users", str(users), "--data-dir", str(tmp_path / "runs"))
    assert served.returncode == 2 and "not a users file rig-daq wrote" in served.stderr
    nobody = cli("serve", "--config", str(ROOT / "deploy" / "rig.example.toml"), "--users",
                     str(tmp_path / "none.json"), "--data-dir", str(tmp_path / "runs"))
    assert nobody.returncode == 2 and "no one can sign in" in nobody.stderr


def test_an_admin_manages_users_over_rest(served):
    server, tokens = served
    with server.client(token=tokens["admin"]) as admin:
        made = admin.post("/users", json={"name": "night-shift", "role": "viewer"})
        assert made.status_code == 201 and made.json()["role"] == "viewer"
        assert admin.post("/users", json={"name": "night-shift", "role": "viewer"}).status_code == 422   # duplicate
        assert admin.post("/users", json={"name": "x", "role": "boss"}).status_code == 422               # no such role
        assert "night-shift" in [u["name"] for u in admin.get("/users").json()]
        with server.client(token=made.json()["token"]) as night:
            assert night.get("/whoami").json() == {"name": "night-shift", "role": "viewer", "may_start": False}
            assert admin.delete("/users/night-shift").status_code == 200
            deadline = time.monotonic() + 5
            while night.get("/rig").status_code != 401:
                assert time.monotonic() < deadline
                time.sleep(0.1)
    audit = (server.manager.data_dir / "audit.jsonl").read_text()
    assert '"endpoint": "POST /users", "outcome": 201' in audit and '"endpoint": "DELETE /users/{name}"' in audit

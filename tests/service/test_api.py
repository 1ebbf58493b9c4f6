"""The REST service against a real uvicorn server: a whole simulated test over HTTP."""

import csv
import io
import json

import pytest

from rig_daq.protocol import MANUAL_ABORT

from .conftest import SHORT, TOKEN, read_stream


def test_health_needs_no_token_everything_else_does(live):
    with live.client(token=None) as anonymous:
        assert anonymous.get("/health").json()["status"] == "ok"
        for method, path in (("GET", "/rig"), ("GET", "/runs"), ("POST", "/runs"), ("GET", "/runs/x"),
                             ("POST", "/runs/x/abort"), ("GET", "/runs/x/files/run.json"), ("GET", "/runs/x/stream")):
            response = anonymous.request(method, path)
            assert response.status_code == 401, path
            assert response.headers["www-authenticate"] == "Bearer"
    with live.client(token="wrong") as intruder:
        assert intruder.get("/rig").status_code == 401


def test_a_whole_simulated_test_over_rest(api, live):
    response = api.post("/runs", json=SHORT)
    assert response.status_code == 201, response.text
    created = response.json()
    run_id = created["id"]
    assert created["expected"]["limit"] is None and "no limit" in created["expected"]["words"]
    assert created["url"].endswith(f"/runs/{run_id}")
    assert api.post("/runs", json=SHORT).status_code == 409
    events = read_stream(api, run_id)
    kinds = {k for k, _ in events}
    assert {"run", "phase", "plc", "thermocouples", "thermal", "prediction", "end"} <= kinds
    estimates = [d for k, d in events if k == "prediction"]
    assert all(d["limit"] is None and "not a safety function" in d["note"] for d in estimates)
    phases = [d["phase"] for k, d in events if k == "phase"]
    assert phases[-1] == "done" and "braking" in phases
    assert events[-1][1]["outcome"] == "completed"
    live.manager.wait(30)
    meta = api.get(f"/runs/{run_id}").json()
    assert meta["outcome"] == "completed" and meta["operator"] == "api" and "progress" not in meta
    assert run_id in [r["id"] for r in api.get("/runs").json()]
    plc = api.get(f"/runs/{run_id}/files/plc.csv")
    assert plc.status_code == 200
    rows = list(csv.DictReader(io.StringIO(plc.text)))
    assert rows[0].keys() >= {"t_s", "utc", "phase", "braking_power_w"} and len(rows) > 700
    image = next(r for r in csv.DictReader(io.StringIO(api.get(f"/runs/{run_id}/files/thermal.csv").text)))
    assert api.get(f"/runs/{run_id}/files/{image['file']}").content[:2] == b"\xff\xd8"
    rig = api.get("/rig").json()
    assert rig["state"] == "idle" and rig["readings"] == {}         # nothing is read between tests


def test_abort_is_a_safe_stop_and_idempotent(api, live):
    run_id = api.post("/runs", json={**SHORT, "free_roll_h": 2.0, "braking_h": 2.0}).json()["id"]
    progress = api.get(f"/runs/{run_id}").json()
    assert progress["outcome"] == "running" and "progress" in progress
    assert api.get("/rig").json()["state"] == "running"
    busy = api.post("/runs", json={"plan": "no-such-plan"})   # a plan's cell is a second test too
    assert busy.status_code == 409 and run_id in busy.json()["detail"], busy.text
    first = api.post(f"/runs/{run_id}/abort")
    assert first.status_code == 200 and first.json()["abort_requested"]
    live.manager.wait(60)
    meta = api.get(f"/runs/{run_id}").json()
    assert meta["outcome"] == "aborted" and meta["abort_reason"] == MANUAL_ABORT
    again = api.post(f"/runs/{run_id}/abort")
    assert again.status_code == 200 and again.json()["outcome"] == "aborted"


@pytest.mark.parametrize("body, fragment", [
    ({**SHORT, "braking_power_w": 4500}, "<= 4000 W"),
    ({**SHORT, "braking_power_w": 0}, "braking power must be > 0"),
    ({**SHORT, "free_roll_h": -1}, "free-roll time must be at least 10 s"),
    ({**SHORT, "wheel": "dual-wood"}, "unknown wheel"),
    ({**SHORT, "brake_limit_c": 400}, "needs an explicit override"),
    ({**SHORT, "allow_warm_start": "  "}, "allow_warm_start is the reason to start warm"),
])
def test_bad_requests_are_422_with_the_reason(api, body, fragment):
    response = api.post("/runs", json=body)
    assert response.status_code == 422 and fragment in response.json()["detail"]
    assert api.get("/rig").json()["state"] == "idle"


def test_unknown_runs_and_files_are_404_and_nothing_escapes_the_folder(finished):
    api, run_id = finished
    assert api.get("/runs/nope").status_code == 404
    assert api.post("/runs/nope/abort").status_code == 404
    assert api.get("/runs/nope/stream").status_code == 404
    assert api.get(f"/runs/{run_id}/files/run.json").json()["id"] == run_id
    for name in ("../run.json", "..%2F..%2Fetc%2Fpasswd", "/etc/passwd", "camera/../../x", "missing.csv"):
        assert api.get(f"/runs/{run_id}/files/{name}").status_code == 404, name


def test_stream_of_a_finished_run_ends_at_once(finished):
    api, run_id = finished
    events = read_stream(api, run_id)
    assert [k for k, _ in events] == ["run", "end"]


def test_a_live_stream_refuses_as_every_endpoint_does(api, live):
    run_id = api.post("/runs", json={**SHORT, "free_roll_h": 4.0, "braking_h": 4.0}).json()["id"]
    assert api.get(f"/runs/{run_id}").json()["outcome"] == "running"
    with live.client(token=None) as anonymous:
        response = anonymous.get(f"/runs/{run_id}/stream")
        assert response.status_code == 401 and response.headers["www-authenticate"] == "Bearer"
        assert anonymous.get(f"/runs/{run_id}/stream", headers={"Authorization": f"Basic {TOKEN}"}).status_code == 401
    for query, detail in (("points=1", "greater than or equal to 2"), ("points=20001", "less than or equal to 20000"),
                          ("points=many", "valid integer"), ("since=later", "'start' or 'now'")):
        response = api.get(f"/runs/{run_id}/stream?{query}")
        assert response.status_code == 422 and detail in response.text, (query, response.text)
    with live.client(token="wrong") as intruder:   # ten failed sign-ins: the address's wrong tokens are held
        for _ in range(10):                         # off, as every endpoint holds them; a good token is not
            assert intruder.get("/rig").status_code == 401
        response = intruder.get(f"/runs/{run_id}/stream")
        assert response.status_code == 429 and "too many failed sign-ins" in response.json()["detail"]
    with api.stream("GET", f"/runs/{run_id}/stream") as response:
        assert response.status_code == 200


def test_serve_refuses_to_start_without_a_token(tmp_path):
    import os
    import subprocess
    import sys
    env = {k: v for k, v in os.environ.items() if k != "RIG_DAQ_TOKEN"}
    config = tmp_path / "rig.toml"
    config.write_text("[plc]\nhost = '127.0.0.1'\n")
    out = subprocess.run([sys.executable, "-m", "rig_daq", "serve", "--config", str(config), "--data-dir",
                          str(tmp_path / "runs")], capture_output=True, text=True, timeout=60, env=env)
    assert out.returncode == 2 and "no one can sign in" in out.stderr and "RIG_DAQ_TOKEN" in out.stderr
    assert str(tmp_path / "users.json") in out.stderr                 # where the users would be


def test_cli_client_start_status_watch_abort(live, cli, monkeypatch):
    """The client commands against the live service (in this process: the command's own paths)."""
    monkeypatch.setenv("RIG_DAQ_TOKEN", TOKEN)
    monkeypatch.setenv("RIG_DAQ_URL", live.url)
    out = cli("start", "--wheel", "dual-steel", "--power", "2500", "--free-roll-h", "2", "--braking-h", "2", "--json")
    assert out.returncode == 0, out.stderr
    run_id = json.loads(out.stdout)["id"]
    status = json.loads(cli("status", "--json").stdout)
    assert status["rig"]["run_id"] == run_id and status["rig"]["state"] == "running"
    busy = cli("start", "--wheel", "dual-steel", "--power", "2500")
    assert busy.returncode == 2 and "409" in busy.stderr
    assert "safe stop requested" in cli("abort").stdout
    watched = cli("watch", run_id)
    assert watched.returncode in (0, 3) and run_id in watched.stdout
    live.manager.wait(60)
    assert "aborted" in cli("abort", run_id).stdout
    assert "no test is running" in cli("abort").stderr
    assert cli("start", "--wheel", "dual-steel", "--power", "9000").returncode == 2
    drill = cli("start", "--wheel", "dual-steel", "--power", "2500", "--free-roll-h", "0.1", "--braking-h", "0.1",
                "--fault", "drive-fault@braking+1m", "--json")
    assert drill.returncode == 0, drill.stderr
    drilled = json.loads(drill.stdout)
    live.manager.wait(120)
    meta = json.loads(cli("status", "--json").stdout)["runs"]
    [run] = [r for r in meta if r["id"] == drilled["id"]]
    assert run["drills"] == ["drive-fault@braking+1m"] and run["abort_reason"].startswith("drive fault")
    monkeypatch.delenv("RIG_DAQ_TOKEN")
    no_token = cli("status")
    assert no_token.returncode == 2 and "RIG_DAQ_TOKEN" in no_token.stderr


def test_a_fault_drill_over_rest_ends_aborted_with_its_reason_streamed_as_logged(api, live):
    response = api.post("/runs", json={**SHORT, "faults": ["drive-fault@braking+1m"]})
    assert response.status_code == 201, response.text
    run_id = response.json()["id"]
    streamed = [d for k, d in read_stream(api, run_id) if k == "event"]     # its events as they are logged
    live.manager.wait(120)
    meta = api.get(f"/runs/{run_id}").json()
    assert meta["outcome"] == "aborted" and meta["abort_reason"].startswith("drive fault: ")
    assert meta["drills"] == ["drive-fault@braking+1m"] and meta["drills_fired"][0]["fault"] == meta["drills"][0]
    events = api.get(f"/runs/{run_id}/files/events.csv").text
    assert "fault drill drive-fault@braking+1m" in events and "safe stop: axle unloaded" in events
    assert any(e["kind"] == "drill" and "drive-fault" in e["message"] for e in streamed)
    assert any(e["kind"] == "fault" and "abort: drive fault" in e["message"] for e in streamed)
    logged = [r for r in csv.DictReader(io.StringIO(events)) if r["kind"] != "phase"]
    assert [e["message"] for e in streamed] == [r["message"] for r in logged]


@pytest.mark.parametrize("faults, words", [
    (["melt-down@5m"], "unknown fault 'melt-down'"),
    (["plc-drop@later"], "bad time"),
    (["plc-drop@braking+1h"], "after the end of braking"),
])
def test_bad_fault_drills_are_422_and_start_nothing(api, live, faults, words):
    response = api.post("/runs", json={**SHORT, "faults": faults})
    assert response.status_code == 422 and words in response.json()["detail"]
    assert api.get("/runs").json() == []


def test_every_problem_of_a_start_is_named_by_its_field(api):
    response = api.post("/runs", json={**SHORT, "braking_power_w": 9999, "free_roll_h": -1,
                                       "faults": ["melt-down@5m"]})
    assert response.status_code == 422
    fields = response.json()["fields"]
    assert set(fields) == {"braking_power_w", "free_roll_h", "faults"}, fields
    assert "unknown fault 'melt-down'" in fields["faults"] and "4000 W" in fields["braking_power_w"]
    assert api.get("/runs").json() == []


def test_a_rig_slower_to_open_than_the_start_waits_leaves_nothing_running(api, live):
    """The simulator takes about a second to open; a start that waits less answers 503 and the
    test never begins (before: HTTP 500 from a KeyError while the test started anyway)."""
    live.manager.start_timeout_s = 0.01
    response = api.post("/runs", json=SHORT)
    assert response.status_code == 503 and "nothing was started" in response.json()["detail"], response.text
    live.manager.wait(60)                                  # the test thread closes the rig and ends
    assert live.manager.test is None and api.get("/runs").json() == []
    assert not [p for p in live.manager.data_dir.iterdir() if p.is_dir()]   # no run folder (audit.jsonl has the 503)
    live.manager.start_timeout_s = 60.0
    assert api.post("/runs", json=SHORT).status_code == 201   # the rig is free again


def test_drills_need_the_simulator_and_descriptions_read_the_protocol(tmp_path, api):
    from rig_daq.config import RigConfig
    from rig_daq.protocol import RequestError, TestRequest
    from rig_daq.service.manager import RunManager

    lab = RunManager(RigConfig(), tmp_path / "lab", sim=False)
    with pytest.raises(RequestError, match="fault drills need the simulator"):
        lab.start(TestRequest("dual-steel", 2500, 0.1, 0.1), ["plc-drop@braking+1m"])
    from rig_daq.service.app import create_app

    assert api.get("/openapi.json").status_code == 404 and api.get("/docs").status_code == 404   # off by default
    schema = create_app(lab, "t" * 16, api_docs=True).openapi()["components"]["schemas"]["RunRequest"]["properties"]
    assert "the protocol's is 300" in schema["brake_limit_c"]["description"]
    assert "the protocol's is 80" in schema["tyre_limit_c"]["description"]
    assert "≤ 4000 W" in schema["braking_power_w"]["description"]


def test_oversized_requests_are_refused_before_anything_starts(api):
    huge = {**SHORT, "operator": "x" * 2_000_000}                     # 2 MB: refused at the door
    response = api.post("/runs", json=huge)
    assert response.status_code == 413 and "request body too large" in response.json()["detail"]

    def chunks():                                                      # no Content-Length: counted as it comes
        yield b'{"wheel": "dual-steel", "braking_power_w": 2500, "notes": "'
        for _ in range(100):
            yield b"y" * 1024
        yield b'"}'
    response = api.post("/runs", content=chunks(), headers={"content-type": "application/json"})
    assert response.status_code == 413
    long_name = {**SHORT, "operator": "x" * 500}                       # small body, too long a name: 422
    response = api.post("/runs", json=long_name)
    assert response.status_code == 422 and "operator must be text of at most 200 characters" in response.text
    assert api.get("/runs").json() == []

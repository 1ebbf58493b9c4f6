"""A test plan through the service: `POST /runs {"plan"}` starts the next cell (the wheel confirmed
by field when it changes), refusals by field that name no server path, GET /plans and /plans/NAME
as the page reads them, the fit made by the service once the last cell is done, its report's files
(never one outside it), and the webhook's "plan done"."""

import subprocess
import sys
import time
import tomllib

from rig_daq.config import ProtocolConfig, parse_config
from rig_daq.plan import load_plan, new_plan
from rig_daq.plan.file import editing, save_plan
from tests.conftest import FIT_WAIT_S, free_port
from tests.notify.conftest import Hooks
from tests.service.conftest import LiveServer

SHORT = {"free_roll_h": 0.05, "braking_h": 0.1}


def wait_for(get, done, timeout_s=FIT_WAIT_S):
    """``get()`` until ``done(answer)``: a state, polled."""
    deadline = time.monotonic() + timeout_s
    while not done(answer := get()):
        assert time.monotonic() < deadline, f"not within {timeout_s:g} s: {answer}"
        time.sleep(0.1)
    return answer


def test_a_plan_through_the_service_to_its_fit_and_word(tmp_path):
    data = tmp_path / "runs"
    hooks = Hooks(free_port())
    config = parse_config(tomllib.loads(f"""
[rig]
name = "rig-a"
[notify]
webhooks = ["http://127.0.0.1:{hooks.server_port}/hook"]
[notify.smtp]
timeout_s = 2
"""))
    new_plan(data, "night", ["dual-steel", "single-aluminium"], [2000.0], 1, SHORT["free_roll_h"], SHORT["braking_h"],
             ProtocolConfig(), "rig-a", "lab")
    try:
        with LiveServer(data, speed=2000.0, config=config) as live, live.client() as api:
            refused = {
                "no wheel's word": {"plan": "night"},
                "another wheel": {"plan": "night", "wheel": "dual-cfrp"},
                "another power": {"plan": "night", "wheel": "dual-steel", "braking_power_w": 3000},
                "a path": {"plan": "../night"},
                "no such plan": {"plan": "nope"},
                "nothing": {},
            }
            answers = {why: api.post("/runs", json=body) for why, body in refused.items()}
            assert {why: a.status_code for why, a in answers.items()} == dict.fromkeys(refused, 422)
            fields = {why: a.json()["fields"] for why, a in answers.items()}
            assert fields["no wheel's word"] == {"wheel": "confirm that the dual-steel wheel is on the rig"}
            assert set(fields["another wheel"]) == {"wheel"} and set(fields["another power"]) == {"braking_power_w"}
            assert set(fields["a path"]) == {"plan"} and set(fields["nothing"]) == {"wheel", "braking_power_w"}
            assert "its plans: night" in answers["no such plan"].json()["detail"]
            assert all(str(tmp_path) not in a.text for a in answers.values())   # no server path in a refusal
            assert api.get("/runs").json() == []                              # nothing started

            first = api.post("/runs", json={"plan": "night", "wheel": "dual-steel", "operator": "night shift"})
            assert first.status_code == 201, first.text
            live.manager.wait(120)
            view = api.get("/plans/night").json()
            assert [c["status"] for c in view["cells"]] == ["done", "to do"]
            assert view["cells"][0]["run_id"] == first.json()["id"] and view["cells"][0]["figures"]["shoe_max_c"] > 25
            assert view["next"] | {} == {"wheel": "single-aluminium", "power_w": 2000.0, "repeat": 1, "cell": 2,
                                         "wheel_before": "dual-steel", "wheel_changes": True}
            assert api.post("/runs", json={"plan": "night"}).json()["fields"] == \
                {"wheel": "confirm that the single-aluminium wheel is on the rig"}
            second = api.post("/runs", json={"plan": "night", "wheel": "single-aluminium"})
            assert second.status_code == 201, second.text
            assert api.get(f"/runs/{second.json()['id']}").json()["plan"]["cell"] == 2
            live.manager.wait(120)

            plan = wait_for(lambda: api.get("/plans/night").json(),
                            lambda v: (v["done"] or {}).get("outcome") not in (None, "fitting"))
            plan_done = plan["done"]
            assert plan["complete"] and plan["done"]["outcome"] == "fitted", plan["done"]
            assert plan["done"]["runs"] == [first.json()["id"], second.json()["id"]]
            listed = api.get("/plans").json()
            assert [(p["name"], p["counts"]["done"], p["next"]) for p in listed] == [("night", 2, None)]
            report = api.get("/plans/night/report/report.md")
            assert report.status_code == 200 and "RMSE" in report.text
            for bad in ("..%2Fnight.json", ".rig-daq-written", "nope.md", "report.txt"):
                assert api.get(f"/plans/night/report/{bad}").status_code == 404, bad
            missing = api.get("/plans/nope")
            assert missing.status_code == 404 and str(tmp_path) not in missing.text
            word = wait_for(lambda: [b for b in hooks.bodies if b["event"] == "plan done"], bool, 30)
            assert word[0]["plan"] == "night" and word[0]["outcome"] == "fitted" and word[0]["rig"] == "rig-a"
            assert f"{plan['done']['rmse_pct']:.2f} %" in word[0]["text"]
            assert sorted(b["event"] for b in hooks.bodies) == ["plan done", "test ended", "test ended"]

        # a service stopped mid-fit: the plan says "fitting" by a process that is gone; the next start fits it
        gone = subprocess.Popen([sys.executable, "-c", "pass"])
        gone.wait()
        with editing(data, "night"):
            plan = load_plan(data, "night")
            plan.done = {"outcome": "fitting", "pid": gone.pid, "utc": "2026-12-22T03:00:00+00:00"}
            save_plan(data, plan)
        new_plan(data, "evil", ["dual-steel"], [1000.0], 1, 0.1, 0.1, ProtocolConfig(), "rig-a")
        outside = tmp_path / "outside"
        outside.mkdir()
        (outside / "secret.json").write_text('{"secret": 1}')
        (data / "plans" / "evil.report").symlink_to(outside)
        with LiveServer(data, speed=2000.0, config=config) as live, live.client() as api:
            again = wait_for(lambda: api.get("/plans/night").json()["done"], lambda d: d["outcome"] == "fitted")
            assert again["rmse_pct"] == plan_done["rmse_pct"] and again["utc"] >= plan_done["utc"]
            assert api.get("/plans/evil/report/secret.json").status_code == 404   # never through a link
    finally:
        hooks.close()

"""What the dashboard relies on: late joiners get the run so far, the series, file lists, field errors."""

import csv
import io
import json
import threading
import time

import pytest

from .conftest import SHORT, read_stream

LONGER = {**SHORT, "free_roll_h": 0.2, "braking_h": 0.2}   # 25 min of test time: joins at 5 and 10 min


def wait_running(api, run_id, t_s, timeout_s=60.0):
    """Until the run is at least ``t_s`` into its test time; it must still be running then."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        meta = api.get(f"/runs/{run_id}").json()
        assert meta["outcome"] == "running", f"the run ended before {t_s} s of test time"
        if (meta.get("progress") or {}).get("t_s", 0.0) >= t_s:
            return
        time.sleep(0.01)   # a poll of the run's state
    raise AssertionError(f"the run did not reach {t_s} s of test time within {timeout_s} s")


def rows(api, run_id, name):
    return list(csv.DictReader(io.StringIO(api.get(f"/runs/{run_id}/files/{name}").text)))


def test_every_subscriber_ends_with_every_sample_however_late_it_joins(api, live):
    run_id = api.post("/runs", json=LONGER).json()["id"]
    results = {}

    def subscribe(name, query=""):
        results[name] = read_stream(api, run_id, query)

    early = threading.Thread(target=subscribe, args=("early",))
    early.start()
    wait_running(api, run_id, 600.0)                                   # into the free roll
    threads = [early, threading.Thread(target=subscribe, args=("late",)),
               threading.Thread(target=subscribe, args=("dashboard", "?points=20000"))]
    for t in threads[1:]:
        t.start()
    for t in threads:
        t.join(240)
    live.manager.wait(60)
    thermocouples = rows(api, run_id, "thermocouples.csv")
    plc_times = [round(float(r["t_s"]), 3) for r in rows(api, run_id, "plc.csv")]
    for name in ("early", "late"):
        tc = [d for k, d in results[name] if k == "thermocouples"]
        assert len(tc) == len(thermocouples), name                    # every 10 Hz sample, none twice
        assert [round(d["t_s"], 3) for k, d in results[name] if k == "plc"] == plc_times, name
    dashboard = results["dashboard"]
    history = next(d for k, d in dashboard if k == "history")
    assert 0 < len(history["series"]["t_s"]) < len(plc_times)        # joined mid-run: some history, not all
    live_plc = [round(d["t_s"], 3) for k, d in dashboard if k == "plc"]
    assert [round(t, 3) for t in history["series"]["t_s"]] + live_plc == plc_times   # history then live, no seam
    assert [p["phase"] for p in history["phases"]][:3] == ["checks", "loading", "spin-up"]
    assert dashboard[-1][1]["outcome"] == "completed"


def test_the_history_is_thinned_to_the_points_asked_and_keeps_the_newest_row(api, live):
    run_id = api.post("/runs", json={**SHORT, "free_roll_h": 4.0, "braking_h": 4.0}).json()["id"]
    wait_running(api, run_id, 600.0)   # 600 PLC rows and more thermocouple rows for 50 points
    with api.stream("GET", f"/runs/{run_id}/stream?points=50", timeout=60) as response:
        lines = response.iter_lines()
        assert next(lines) == "event: run"
        next(lines), next(lines)
        assert next(lines) == "event: history"
        history = json.loads(next(lines)[6:])
    series = history["series"]
    assert 2 <= len(series["t_s"]) <= 50 and set(series) >= {"shoe_c", "tyre_avg_c", "braking_power_w"}
    assert all(len(v) == len(series["t_s"]) for v in series.values())
    assert series["t_s"] == sorted(series["t_s"])
    api.post(f"/runs/{run_id}/abort")
    live.manager.wait(60)
    plc = rows(api, run_id, "plc.csv")
    assert series["t_s"][-1] <= float(plc[-1]["t_s"])


def test_a_finished_runs_series_come_from_its_files(finished):
    api, run_id = finished
    view = api.get(f"/runs/{run_id}/series", params={"points": 20000}).json()
    plc, tcs = rows(api, run_id, "plc.csv"), rows(api, run_id, "thermocouples.csv")
    series = view["series"]
    assert len(series["t_s"]) == len(plc) and view["run"]["outcome"] == "completed"
    i = [n for n, r in enumerate(plc) if r["phase"] == "braking"][-10]   # one row, worked out by hand from the CSVs
    t = float(plc[i]["t_s"])
    shoe_then = [r["shoe_c"] for r in tcs if float(r["t_s"]) <= t][-1]
    assert series["shoe_c"][i] == (None if shoe_then == "" else pytest.approx(float(shoe_then), abs=1e-3))
    assert series["braking_power_w"][i] == pytest.approx(float(plc[i]["braking_power_w"]), abs=1e-3)
    assert [p["phase"] for p in view["phases"]][-1] == "done"
    thin = api.get(f"/runs/{run_id}/series", params={"points": 100}).json()["series"]
    assert len(thin["t_s"]) <= 100 and thin["t_s"][-1] == series["t_s"][-1]
    assert api.get(f"/runs/{run_id}/series", params={"points": 1}).status_code == 422
    assert api.get("/runs/nope/series").status_code == 404


def test_file_list_protocol_and_field_errors(finished):
    api, run_id = finished
    response = api.post("/runs", json={**SHORT, "braking_power_w": 9999, "operator": "x" * 201})
    assert response.status_code == 422
    fields = response.json()["fields"]
    assert "9999" in fields["braking_power_w"] and "200 characters" in fields["operator"]
    names = {f["name"] for f in api.get(f"/runs/{run_id}/files").json()}
    assert {"run.json", "plc.csv", "thermocouples.csv", "events.csv"} <= names
    assert any(n.startswith("camera/") for n in names) and "run.lock" not in names
    assert api.get("/runs/nope/files").status_code == 404
    expected = api.get("/expected", params={"wheel": "single-aluminium", "braking_power_w": 4000}).json()
    assert expected["limit"] == "tyre" and "about 2.4 h into braking" in expected["words"]
    refused = api.get("/expected", params={"wheel": "single-aluminium", "braking_power_w": 9999})
    assert refused.status_code == 422 and "9999" in refused.json()["fields"]["braking_power_w"]
    protocol = api.get("/protocol").json()
    assert "single-aluminium" in protocol["wheels"] and protocol["brake_limit_c"] == 300
    assert protocol["simulated"] is True


def test_the_page_needs_no_token_its_data_does(live):
    with live.client(token=None) as anonymous:
        page = anonymous.get("/")
        assert page.status_code == 200 and "/static/js/main.js" in page.text and "uPlot.iife.min.js" in page.text
        assert "cdn" not in page.text.lower()                         # offline lab PCs: everything is local
        assert anonymous.get("/static/uplot/uPlot.iife.min.js").status_code == 200
        assert "MIT" in anonymous.get("/static/uplot/LICENSE").text
        for module in ("main", "core", "chart", "live", "runs", "compare"):   # the page's ES modules
            assert anonymous.get(f"/static/js/{module}.js").status_code == 200, module
        for path in ("/protocol", "/runs/x/series", "/runs/x/files"):
            assert anonymous.get(path).status_code == 401, path


def test_since_now_gives_only_new_items(api, live):
    run_id = api.post("/runs", json=SHORT).json()["id"]
    wait_running(api, run_id, 300.0)
    events = read_stream(api, run_id, "?since=now")
    live.manager.wait(60)
    plc = [d["t_s"] for k, d in events if k == "plc"]
    written = rows(api, run_id, "plc.csv")
    assert plc and plc[0] > float(written[0]["t_s"]) and len(plc) < len(written)
    assert [round(t, 3) for t in plc] == [round(float(r["t_s"]), 3) for r in written][-len(plc):]
    assert api.get(f"/runs/{run_id}/stream", params={"since": "yesterday"}).status_code == 422

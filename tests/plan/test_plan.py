"""The lab's test plan: cells from runs, the next cell and the wheel a person confirms, `rig-daq run
--plan` on the simulator from the first cell to the fit at the end, an aborted cell run again until it
is accepted, and a plan's files never written through what rig-daq did not write."""

import io
import json
import os

import pandas as pd
import pytest

from rig_daq.config import ProtocolConfig
from rig_daq.plan import (
    ABORTED,
    DONE,
    RUNNING,
    TO_DO,
    PlanError,
    confirm_wheel,
    load_plan,
    new_plan,
    next_test,
    plan_path,
    states,
)
from rig_daq.plan.cells import accept
from rig_daq.plan.file import editing, save_plan
from rig_daq.schema import RunMeta

PROTOCOL = ProtocolConfig()
SHORT = {"free_roll_h": 0.05, "braking_h": 0.1}   # 6 min of braking: 12 points of the fit's 30 s grid


def plan_of(tmp_path, wheels=("dual-steel", "single-aluminium"), powers=(2000.0,), repeats=1, name="night"):
    return new_plan(tmp_path, name, list(wheels), list(powers), repeats, SHORT["free_roll_h"], SHORT["braking_h"],
                    PROTOCOL, "rig-a", "tester")


def run(name, cell, outcome, started, plan="night", reason=None, source="simulated"):
    return RunMeta(id=name, wheel=cell.wheel, outcome=outcome, started_utc=started, abort_reason=reason,
                   source=source, plan={"name": plan, **cell.as_json()})


def test_each_cell_takes_its_state_from_its_runs(tmp_path):
    plan = plan_of(tmp_path, powers=(1000.0, 2000.0))
    a, b, c, d = plan.cells()
    assert [x.label for x in (a, d)] == ["dual-steel at 1000 W, repeat 1", "single-aluminium at 2000 W, repeat 1"]
    runs = [run("r1", a, "aborted", "2026-01-01T01", reason="brake limit"), run("r2", a, "completed", "2026-01-01T02"),
            run("r3", b, "interrupted", "2026-01-01T03"), run("r4", c, "running", "2026-01-01T04"),
            run("x", b, "completed", "2026-01-01T05", plan="another plan")]
    got = {s.cell: s for s in states(plan, runs)}
    assert (got[a].status, got[a].run.id, got[a].runs) == (DONE, "r2", ("r1", "r2"))   # a completed run decides
    assert (got[b].status, got[b].run.id) == (ABORTED, "r3")     # another plan's run is not this plan's
    assert got[c].status == RUNNING and got[d].status == TO_DO
    with pytest.raises(PlanError, match="is running .run r4.; one test at a time"):
        next_test(plan, runs)
    after = runs[:3]
    upcoming = next_test(plan, after)
    assert (upcoming.cell, upcoming.index, upcoming.wheel_before) == (b, 2, "dual-steel")   # aborted: run again
    confirm_wheel(upcoming, None)                                  # the same wheel as the last test: no word needed
    assert upcoming.run_json() == {"name": "night", "wheel": "dual-steel", "power_w": 2000.0, "repeat": 1,
                                   "cell": 2, "cells": 4}


def test_the_plan_sets_the_power_and_times_and_a_person_the_wheel(tmp_path):
    plan = plan_of(tmp_path)
    first, second = plan.cells()
    upcoming = next_test(plan, [])
    with pytest.raises(PlanError, match="no test ran here before: mount the dual-steel wheel and confirm it") as e:
        confirm_wheel(upcoming, None)
    assert e.value.fields == {"wheel": "confirm that the dual-steel wheel is on the rig"}
    with pytest.raises(PlanError, match="the wheel is dual-steel, not dual-cfrp"):
        confirm_wheel(upcoming, "dual-cfrp")
    confirm_wheel(upcoming, "dual-steel")
    with pytest.raises(PlanError) as e:
        next_test(plan, [], power_w=3000, braking_h=4)
    assert set(e.value.fields) == {"braking_power_w", "braking_h"}
    assert "has a braking power of 2000 W, not 3000" in str(e.value)
    later = next_test(plan, [run("r1", first, "completed", "2026-01-01T01")])
    assert later.cell == second and later.wheel_changes and later.wheel_before == "dual-steel"
    with pytest.raises(PlanError, match="the last test ran dual-steel: mount the single-aluminium wheel"):
        confirm_wheel(later, None)
    imported = run("old", second, "imported", "2026-01-01T02", plan="x", source="imported")
    assert next_test(plan, [run("r1", first, "completed", "2026-01-01T01"), imported]).wheel_before == "dual-steel"
    both = [run("r1", first, "completed", "2026-01-01T01"), run("r2", second, "completed", "2026-01-01T02")]
    with pytest.raises(PlanError, match="plan night is done: every one of its 2 cells has its run"):
        next_test(plan, both)


def test_a_bad_plan_is_refused_by_field_and_writes_nothing(tmp_path):
    with pytest.raises(PlanError) as e:
        new_plan(tmp_path, "p", ["dual-steel", "wooden", "dual-steel"], [2000, 9999, -1], 0, 100, None, PROTOCOL, "r")
    assert set(e.value.fields) == {"wheels", "powers_w", "repeats", "free_roll_h"}
    assert "unknown wheel 'wooden'" in e.value.fields["wheels"] and "named twice" in e.value.fields["wheels"]
    assert "4000 W, got 9999" in e.value.fields["powers_w"] and "got -1" in e.value.fields["powers_w"]
    with pytest.raises(PlanError, match="at most 400"):
        new_plan(tmp_path, "p", ["dual-steel", "single-steel"], list(range(100, 2100, 100)), 20, 1, 1, PROTOCOL, "r")
    for name in ("../escape", ".hidden", "a/b", "", "x" * 65, "plan\n"):
        with pytest.raises(PlanError, match="a plan's name is 1 to 64"):
            plan_path(tmp_path, name)
    assert not (tmp_path / "plans").exists() or not list((tmp_path / "plans").glob("*.json"))
    plan_of(tmp_path)
    before = plan_path(tmp_path, "night").read_bytes()
    with pytest.raises(PlanError, match="a plan 'night' exists already"):
        plan_of(tmp_path, wheels=("dual-cfrp",))
    assert plan_path(tmp_path, "night").read_bytes() == before
    with pytest.raises(PlanError, match="no plan 'nope' in .*; its plans: night"):
        load_plan(tmp_path, "nope")


def test_a_plan_file_is_never_written_through_what_rig_daq_did_not_write(tmp_path):
    theirs = tmp_path / "theirs.json"
    theirs.write_text("the lab's own file\n")
    (tmp_path / "plans").mkdir()
    os.symlink(theirs, plan_path(tmp_path, "linked"))
    with pytest.raises(PlanError, match="exists already"):
        plan_of(tmp_path, name="linked")
    plan = plan_of(tmp_path)
    plan.name = "linked"
    with pytest.raises(FileExistsError, match="is a link: rig-daq does not replace it"):
        save_plan(tmp_path, plan)
    assert theirs.read_text() == "the lab's own file\n"
    plan_path(tmp_path, "broken").write_text("{not json")
    with pytest.raises(PlanError, match="cannot be read as a plan"):
        load_plan(tmp_path, "broken")


def test_only_an_aborted_run_of_the_cell_is_accepted_with_a_reason(tmp_path):
    plan = plan_of(tmp_path)
    first, second = plan.cells()
    metas = {}
    for name, cell, outcome, plan_name in (("r1", first, "aborted", "night"), ("r2", second, "completed", "night"),
                                           ("r3", first, "aborted", "another plan")):
        (tmp_path / name).mkdir()
        stopped = run(name, cell, outcome, "2026-01-01T01", reason="brake limit: shoe 300.2 °C", plan=plan_name)
        (tmp_path / name / "run.json").write_text(json.dumps(stopped.as_json()))
        metas[name] = stopped
    with pytest.raises(PlanError, match="the reason to accept a run is text of 1 to"):
        accept(tmp_path, "night", "r1", "  ", "lab")   # no reason
    for other in ("r3", "no-such-run"):                 # another plan's run, a run the data folder lacks
        with pytest.raises(PlanError, match=f"run {other} is not a run of a cell of plan night"):
            accept(tmp_path, "night", other, "the brake hit its limit, as expected at 4 kW", "lab")
    with pytest.raises(PlanError, match="run r2 is completed: only a run that stopped early is accepted"):
        accept(tmp_path, "night", "r2", "it completed", "lab")
    entry = accept(tmp_path, "night", "r1", "the brake hit its limit, as expected", "lab")
    assert entry["abort_reason"] == "brake limit: shoe 300.2 °C" and entry["by"] == "lab"
    assert (entry["wheel"], entry["power_w"], entry["repeat"]) == (first.wheel, first.power_w, 1)   # the run's cell
    with pytest.raises(PlanError, match="accepted already"):
        accept(tmp_path, "night", "r1", "again", "lab")
    got = states(load_plan(tmp_path, "night"), [metas["r1"]])
    assert got[0].status == DONE and got[0].accepted["reason"] == "the brake hit its limit, as expected"
    with editing(tmp_path, "night"):   # the lock is the plan's own: another plan is not held by it
        with editing(tmp_path, "other"):
            pass


def test_the_terminal_asks_for_the_wheel_when_it_changes(tmp_path, monkeypatch, cli):
    plan_of(tmp_path)

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.setattr("sys.stdin", Terminal("n\n"))
    code, _, err = cli("run", "--sim", "--plan", "night", "--out", tmp_path, "--quiet")
    assert code == 2 and "the dual-steel wheel was not confirmed; nothing was started" in err
    assert [p.name for p in tmp_path.iterdir()] == ["plans"]        # no run folder


@pytest.fixture(scope="module")
def night(tmp_path_factory):
    """`rig-daq run --plan` against the simulator, cell by cell, to the fit at the end, with a store:
    made once for every worker (read only); the steps' exit codes and output kept in steps.json."""
    from tests.conftest import Ran, made_once, run_main

    with made_once(tmp_path_factory, "plan-night") as (root, to_make):
        data, store = root / "runs", root / "store"
        if to_make:
            store.mkdir()
            made = run_main("plan", "new", "night", "--wheels", "dual-steel,single-aluminium", "--powers", "2000",
                            "--free-roll-h", SHORT["free_roll_h"], "--braking-h", SHORT["braking_h"], "--rig",
                            "rig-a", "--data-dir", data)
            assert made.returncode == 0, made.stderr
            steps = {"made": made}
            base = ("run", "--sim", "--plan", "night", "--out", data, "--rig", "rig-a", "--store", store, "--quiet")
            steps["unconfirmed"] = run_main(*base)
            steps["first"] = run_main(*base, "--wheel", "dual-steel")
            steps["wrong wheel"] = run_main(*base, "--wheel", "dual-steel")
            steps["tripped"] = run_main(*base, "--wheel", "single-aluminium", "--brake-limit", "30")
            steps["again"] = run_main(*base, "--json")
            steps["past the end"] = run_main(*base)
            (root / "steps.json").write_text(json.dumps({k: list(v) for k, v in steps.items()}))
    steps = {k: Ran(*v) for k, v in json.loads((root / "steps.json").read_text()).items()}
    return data, store, steps


def test_a_plan_runs_cell_by_cell_to_its_fit(night):
    data, store, steps = night
    assert "2 cells (2 wheels × 1 power × 1 repeat)" in steps["made"].stdout
    unconfirmed = steps["unconfirmed"]
    assert unconfirmed.returncode == 2 and "no test ran here before: mount the dual-steel wheel" in unconfirmed.stderr
    assert steps["first"].returncode == 0, steps["first"].stderr
    assert "plan night: 1 of 2 cells done" in steps["first"].stderr
    wrong = steps["wrong wheel"]
    assert wrong.returncode == 2 and "the wheel is single-aluminium, not dual-steel" in wrong.stderr

    tripped = steps["tripped"]
    assert tripped.returncode == 3, tripped.stderr                 # the brake limit, lowered to 30 °C, stops it
    assert "plan night: 1 of 2 cells done" in tripped.stderr
    again = steps["again"]                                         # the aborted cell runs again: same wheel, no word
    assert again.returncode == 0, again.stderr
    meta = json.loads(again.stdout)
    assert meta["plan"] == {"name": "night", "wheel": "single-aluminium", "power_w": 2000.0, "repeat": 1,
                            "cell": 2, "cells": 2}
    events = pd.read_csv(data / meta["id"] / "events.csv")
    assert "plan night: cell 2 of 2 (single-aluminium at 2000 W, repeat 1)" in set(events["message"])
    assert "plan night is done: fitting its 2 runs" in again.stderr
    assert steps["past the end"].returncode == 2 and "plan night is done" in steps["past the end"].stderr

    plan = load_plan(data, "night")
    summary = json.loads((data / "plans" / "night.report" / "summary.json").read_text())
    assert plan.done["outcome"] == "fitted" and plan.done["rmse_pct"] == summary["rmse_pct"]["overall"]
    first_id = json.loads((data / plan.done["runs"][0] / "run.json").read_text())["id"]
    assert plan.done["runs"] == [first_id, meta["id"]]            # the completed runs, not the tripped one
    assert f"overall RMSE is {plan.done['rmse_pct']:.2f} %" in again.stderr
    assert (data / "plans" / "night.report" / "report.md").is_file()
    published = store / "rig=rig-a" / "plans"
    assert (published / "night.json").read_bytes() == (data / "plans" / "night.json").read_bytes()
    assert (published / "night.report" / "report.md").read_bytes() == \
        (data / "plans" / "night.report" / "report.md").read_bytes()


def test_plan_show_gives_each_cell_its_state_run_and_figures(night, cli):
    data, _, _ = night
    code, out, _ = cli("plan", "show", "night", "--data-dir", data, "--json")
    assert code == 0
    view = json.loads(out)
    assert [(c["wheel"], c["power_w"], c["repeat"], c["status"]) for c in view["cells"]] == \
        [("dual-steel", 2000.0, 1, DONE), ("single-aluminium", 2000.0, 1, DONE)]
    second = view["cells"][1]
    assert len(second["runs"]) == 2 and second["run_id"] == second["runs"][1]
    shoe = pd.read_csv(data / second["run_id"] / "thermocouples.csv")["shoe_c"].max()
    assert second["figures"]["shoe_max_c"] == pytest.approx(shoe, abs=1e-3) and second["figures"]["trip"] is None
    assert view["next"] is None and view["complete"] and view["done"]["outcome"] == "fitted"
    code, out, _ = cli("plan", "list", "--data-dir", data)
    assert code == 0 and "night" in out and "the fit: fitted" in out
    code, out, _ = cli("plan", "show", "night", "--data-dir", data)
    assert "report:" in out and "night.report/report.md" in out

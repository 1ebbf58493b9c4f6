"""The Plans page in headless Chromium against `rig-daq serve --sim`: the matrix of cells, "start
next" held until the operator confirms the wheel on the rig, each cell's state, run and key figures
as its test ends, and the fit of the plan's runs with its report once the last cell is done."""

import time

from rig_daq.config import ProtocolConfig
from rig_daq.plan import new_plan
from tests.conftest import FIT_WAIT_S, screenshot, until, watched


def start_next(page, wheel, before):
    """Confirm the wheel (the button waits for it), start, and see it started."""
    page.wait_for_selector("#plan-confirm-row:not([hidden])")
    assert page.text_content("#plan-confirm-text") == f"The {wheel} wheel is mounted on the rig{before}."
    assert page.is_disabled("#plan-start-button")
    page.check("#plan-confirm")
    assert page.is_enabled("#plan-start-button")
    page.fill("#plan-start [name=operator]", "night shift")
    page.click("#plan-start-button")
    page.wait_for_selector("#plan-start-message:has-text('started')")


def test_a_plan_is_run_from_its_page_to_its_fit(served, browser, tmp_path):
    base, link = served
    new_plan(tmp_path / "runs", "night", ["dual-steel", "single-aluminium"], [2000.0], 1, 0.05, 0.1,
             ProtocolConfig(), "rig-a", "lab manager")
    page, problems = watched(browser.new_context(viewport={"width": 1300, "height": 900}))
    page.goto(link)
    page.wait_for_selector("#start-form select option", state="attached")
    page.click("nav >> text=Plans")
    page.click("#plans a:has-text('night')")
    page.wait_for_selector("#plan-matrix .cell")
    assert page.eval_on_selector_all("#plan-matrix .cell", "cells => cells.map(c => c.dataset.status)") == \
        ["to do", "to do"]
    assert page.text_content("#plan-next") == "Next: cell 1 of 2, dual-steel at 2000 W, repeat 1."
    assert "made" in page.text_content("#plan-summary") and "by lab manager" in page.text_content("#plan-summary")

    start_next(page, "dual-steel", "")
    page.wait_for_selector("#plan-matrix .cell[data-status=done]", timeout=60_000)
    done = page.text_content("#plan-matrix .cell[data-status=done]")
    assert "shoe max" in done and "°C" in done
    start_next(page, "single-aluminium", " (the last test ran dual-steel)")
    page.wait_for_selector("#plan-fit:has-text('fitted: overall RMSE')", timeout=FIT_WAIT_S * 1000)
    page.wait_for_selector("#plan-report:not([hidden])")
    assert "RMSE" in page.text_content("#plan-report")
    assert page.eval_on_selector_all("#plan-matrix .cell", "cells => cells.map(c => c.dataset.status)") == \
        ["done", "done"]
    assert page.text_content("#plan-next") == "Every cell is done."
    screenshot(page, "plan.png", tmp_path, "the plan page")
    # a cell stopped early: an operator takes its run as the result from the page, saying why
    import httpx

    new_plan(tmp_path / "runs", "trial", ["dual-steel"], [2000.0], 1, 0.05, 0.1, ProtocolConfig(), "rig-a")
    token = link.split("#token=")[1]
    with httpx.Client(base_url=base, headers={"Authorization": f"Bearer {token}"}, timeout=30) as api:
        started = api.post("/runs", json={"plan": "trial", "wheel": "dual-steel", "brake_limit_c": 30})
        assert started.status_code == 201, started.text
        until(page, "true")
        deadline = time.monotonic() + 60
        while api.get(f"/runs/{started.json()['id']}").json()["outcome"] == "running":
            assert time.monotonic() < deadline
            time.sleep(0.2)
    page.goto(f"{base}/#plan=trial")
    page.wait_for_selector("#plan-matrix .cell[data-status=aborted] form.accept")
    held = page.evaluate("window.rigStats.planPollsHeld")
    page.fill("#plan-matrix form.accept input[name=reason]", "the brake limit, lowered to 30 °C, is the result")
    until(page, f"window.rigStats.planPollsHeld > {held}")            # a poll of the page meanwhile keeps the words
    assert page.input_value("#plan-matrix form.accept input[name=reason]").startswith("the brake limit")
    page.click("#plan-matrix form.accept button")
    page.wait_for_selector("#plan-matrix .cell[data-status=done]")
    assert "accepted by service-token (admin): the brake limit, lowered to 30 °C" in page.text_content("#plan-matrix")
    page.wait_for_selector("#plan-fit:has-text('not fitted')", timeout=FIT_WAIT_S * 1000)   # too short a braking: said
    said = page.text_content("#plan-fit")
    assert "the braking phase lasts only" in said and str(tmp_path) not in said    # runs named, not the server's paths
    page.goto(f"{base}/#plan=night")
    page.wait_for_selector("#plan-report:not([hidden])")
    first = page.get_attribute("#plan-matrix .cell a", "href")
    page.click("#plan-matrix .cell a")                               # a cell links to its run's page
    page.wait_for_selector("#run-files a[data-file='run.json']")
    assert page.text_content("#run-title") == f"Run {first.removeprefix('#run=')}"
    until(page, "document.querySelector('#run-summary').textContent.includes('completed')")
    assert problems == []

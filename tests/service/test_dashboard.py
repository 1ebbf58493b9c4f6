"""The dashboard in a real browser: headless Chromium (Debian's) driven by Playwright, against a real
`rig-daq serve --sim` process. Skipped without Chromium or Playwright, except under CI, where it fails."""

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

from tests.conftest import free_port, open_run_page, screenshot, until, watched


def rows(page) -> int:
    return page.evaluate("window.rigStats.rows")


def test_a_technician_runs_and_aborts_a_test_from_the_browser(served, browser, tmp_path):
    base, link = served
    wrong, _ = watched(browser.new_context())
    wrong.goto(f"{base}/#token=not-the-token")
    wrong.wait_for_selector("#login:not([hidden])")
    assert "token was refused" in wrong.text_content("#login-message")
    assert "not-the-token" not in wrong.url                         # the fragment is taken out of the address bar

    page, problems = watched(browser.new_context(viewport={"width": 1300, "height": 1000}))
    page.goto(link)
    page.wait_for_selector("#start-form select option", state="attached")
    assert "#token=" not in page.url
    page.fill("[name=braking_power_w]", "9999")
    page.click("#start-form button[type=submit]")
    error = page.wait_for_selector("[data-field=braking_power_w]:has-text('9999')")
    assert "4000 W" in error.text_content()
    assert problems == ["Failed to load resource: the server responded with a status of 422 (Unprocessable Entity)"]
    problems.clear()
    assert page.text_content("#run-id") == "—"                     # nothing started

    page.select_option("[name=wheel]", "single-aluminium")
    page.fill("[name=braking_power_w]", "4000")                   # the form says what the model expects…
    page.wait_for_selector("#expected:has-text('tyre limit (80 °C) about 2.4 h into braking')")
    page.fill("[name=free_roll_h]", "0.1")
    page.fill("[name=braking_h]", "1")
    page.fill("[name=operator]", "browser test")
    page.click("#start-form button[type=submit]")
    page.wait_for_selector("#start-message:has-text('started')")
    assert "model expects" in page.text_content("#expected")
    run_id = page.text_content("#start-message").split()[-1]
    until(page, "window.rigStats.rows > 5")
    until(page, "document.querySelector('#start-form button[type=submit]').disabled")   # one test at a time
    first = rows(page)
    page.wait_for_selector("#phase:has-text('braking')", timeout=60_000)
    until(page, f"window.rigStats.rows > {first + 30}")   # the plot's points grow
    page.wait_for_selector("#prediction:has-text('not a safety function')", timeout=30_000)
    assert "braking" in page.text_content("#events")
    assert page.text_content("#clock").endswith(", lumped plant")   # which simulator: the model's own physics
    assert "Limits in force" in page.text_content("#readings")
    assert "brake 300 °C · tyre 80 °C" in page.text_content("#readings")        # units from the run folder's schema
    screenshot(page, "dashboard.png", tmp_path, "the dashboard during braking")

    other, other_problems = watched(browser.new_context())        # a second PC: the same run, history first
    other.goto(link)
    other.wait_for_selector(f"#run-id:has-text('{run_id}')")
    until(other, "window.rigStats.rows > 30")
    assert other.text_content("#phase") == "braking"

    page.on("dialog", lambda dialog: dialog.accept())               # the abort asks to confirm
    page.click("#abort")
    page.wait_for_selector("#outcome:has-text('aborted')", timeout=60_000)
    assert "manual abort by service-token (admin)" in page.text_content("#outcome")   # what, and who
    other.wait_for_selector("#outcome:has-text('aborted: manual abort')", timeout=60_000)
    assert page.text_content("#start-message") == "" and page.text_content("#expected") == ""   # gone with it
    until(page, "!document.querySelector('#start-form button[type=submit]').disabled")
    listed = "items => items.map(i => [i.textContent, i.className])"
    mine, theirs = (p.eval_on_selector_all("#events li", listed) for p in (page, other))
    assert mine == theirs                          # one order in every tab: followed live, or joined mid-run
    classes = {text.split(": ", 1)[1]: cls for text, cls in mine if text.split()[1].startswith("operator")}
    assert classes["started by service-token (admin)"] == "operator"              # not red like a stop
    assert classes["safe stop asked for by service-token (admin)"] == classes["abort: manual abort"] == "operator stop"

    summary = open_run_page(page, run_id, "aborted")
    assert "aborted: manual abort by service-token" in summary and "operator browser test" in summary
    assert page.text_content("#run-simulated") == "SIMULATED — not a test of a wheel · lumped plant"   # not a wheel's
    assert "The simulator's clock" in page.text_content("#run-clock")
    with page.expect_download() as download:
        page.click("#run-files a[data-file='run.json']")
    saved = Path(download.value.path())
    assert json.loads(saved.read_text())["id"] == run_id
    until(page, "Number(document.querySelector('#run-plot').dataset.rows) > 30")   # drawn from its files
    legend = page.text_content("#run-plot .panel-temps .u-legend")
    assert "bolt" in legend and "(model)" not in legend          # every channel recorded; no model line drawn
    low, high = map(float, page.get_attribute("#run-plot", "data-power").split())
    assert low == 0 and 4000 <= high <= 5000                      # its own panel, from 0 W
    assert page.is_visible("#run-plot .panel-power") and page.query_selector("#plot .panel-power")   # and the live one
    screenshot(page, "run.png", tmp_path, "a finished run's page")
    assert problems == [] and other_problems == []


def test_a_token_that_changes_under_the_page_gets_a_clear_message(served, browser):
    base, link = served
    page, _ = watched(browser.new_context())
    page.goto(link)
    page.wait_for_selector("#start-form select option", state="attached")
    page.evaluate("sessionStorage.setItem('rig-daq-token', 'expired'); window.rigSession.token = 'expired'")
    page.click("text=Runs")
    page.wait_for_selector("#login:not([hidden])")
    assert "token was refused" in page.text_content("#login-message")
    page.fill("#token", link.split("#token=")[1])                   # pasting the right one logs in again
    page.click("#login-form button")
    page.wait_for_selector("#login", state="hidden")
    page.wait_for_selector("#runs-view", state="visible")          # back where the user was going


def event_times(page, selector):
    """The listed events' test times, as shown (oldest first)."""
    def seconds(text):
        h, m, s = text.split()[0].split(":")
        return int(h) * 3600 + int(m) * 60 + int(s)
    return [seconds(t) for t in page.eval_on_selector_all(f"{selector} li", "items => items.map(i => i.textContent)")]


def test_what_a_first_week_found_on_the_dashboard(served, browser):
    """What a first week in the lab found on the dashboard, each as a user met it: events of a late
    joiner in time order, a run page with every event, the token link in a tab already on a run
    page, no stale readings once idle, the progress bar's labels within their parts, the braking
    line in the braking phase's own hours, and one resize listener per plot however many pages are
    visited."""
    import httpx

    base, link = served
    token = link.split("#token=")[1]
    with httpx.Client(base_url=base, headers={"Authorization": f"Bearer {token}"}, timeout=30) as api:
        run_id = api.post("/runs", json={"wheel": "dual-steel", "braking_power_w": 2500, "free_roll_h": 0.1,
                                         "braking_h": 0.3}).json()["id"]
        page, problems = watched(browser.new_context(viewport={"width": 1300, "height": 1000}))
        page.goto(link)
        page.wait_for_selector("#phase:has-text('braking')", timeout=60_000)    # joined mid-run
        page.wait_for_selector("#progress-text:has-text('of 0.30 h done')")
        text = page.text_content("#progress-text")
        assert text.startswith("braking: ") and "the whole test:" in text, text
        # one look in the page: the bar is drawn anew each second
        parts = page.eval_on_selector_all("#phase-bar div", """cells => cells.map(c => {
            const s = c.querySelector("span"), box = c.getBoundingClientRect(), name = s.getBoundingClientRect();
            return {title: c.title, shown: !s.hidden, inside: name.right <= box.right + 0.5,
                    whole: s.scrollWidth <= s.clientWidth + 1};
        })""")
        for part in parts:                                  # a label whole inside its part, or none (its title)
            assert not part["shown"] or (part["inside"] and part["whole"]), part
        assert sum(p["shown"] for p in parts) >= 2, parts
        times = event_times(page, "#events")
        assert len(times) >= 5 and times == sorted(times), times                # oldest first
        page.wait_for_selector("#outcome:has-text('completed')", timeout=120_000)
        page.wait_for_selector("#progress-text:has-text('No test is running')")
        readings = page.text_content("#readings")                              # nothing read between tests
        assert "braking power—" in readings and "km/h" not in readings, readings   # the schema's label

        logged = api.get(f"/runs/{run_id}/files/events.csv").text.strip().splitlines()[1:]
        for _ in range(3):                                                      # a run page, the runs, again
            open_run_page(page, run_id, "completed")
            until(page, "Number(document.querySelector('#run-plot').dataset.rows) > 30")
        assert len(event_times(page, "#run-events")) == len(logged)             # "phase: checks" too
        assert page.text_content("#run-events li:first-child").endswith("phase: checks")
        assert page.evaluate("window.rigStats.resizeListeners") == 2            # the live plot and the run plot

        page.goto(link)                                                         # the mailed link, same tab
        page.wait_for_selector("#live-view", state="visible")
        assert "#token=" not in page.url and page.is_visible("#start-form")
        assert problems == []


def test_a_viewer_sees_no_start_form_but_may_stop_the_test(browser, tmp_path):
    """Signed in as a viewer: the page shows who, hides the start form, and its abort works."""
    from rig_daq.service.users import Directory, UsersFile
    from tests.service.conftest import TOKEN, LiveServer

    users = UsersFile(tmp_path / "users.json")
    viewer, operator = users.add("watcher", "viewer"), users.add("t.ndlovu", "operator")
    with LiveServer(tmp_path / "runs", speed=150.0, users=Directory(users.path, TOKEN)) as server:
        page, problems = watched(browser.new_context(viewport={"width": 1300, "height": 1000}))
        page.goto(f"{server.url}/#token={viewer}")
        page.wait_for_selector("#whoami:has-text('watcher (viewer)')")
        assert not page.is_visible("#start-form") and page.is_visible("#viewer-note")
        assert page.is_visible("#abort")
        with server.client(token=operator) as client:
            run_id = client.post("/runs", json={"wheel": "dual-steel", "braking_power_w": 2500, "free_roll_h": 0.5,
                                                "braking_h": 0.5}).json()["id"]
        page.wait_for_selector(f"#run-id:has-text('{run_id}')")
        page.wait_for_selector("#abort:not([disabled])")
        page.on("dialog", lambda dialog: dialog.accept())
        page.click("#abort")
        page.wait_for_selector("#outcome:has-text('aborted: manual abort by watcher (viewer)')", timeout=60_000)
        server.manager.wait(60)
        meta = json.loads((tmp_path / "runs" / run_id / "run.json").read_text())
        assert meta["started_by"] == {"name": "t.ndlovu", "role": "operator"}
        assert meta["aborted_by"] == {"name": "watcher", "role": "viewer"}
        assert problems == []                      # the page works under its Content-Security-Policy


def test_the_dashboard_over_https(browser, tmp_path):
    """`rig-daq serve --tls-cert/--tls-key` with a certificate of a lab CA made here (Chromium is told
    to accept that CA's certificate, as a lab PC that trusts it does)."""
    import ssl

    import httpx
    import trustme

    ca = trustme.CA(organization_name="test lab")
    cert = ca.issue_cert("127.0.0.1")
    crt, key = tmp_path / "rig.crt", tmp_path / "rig.key"
    cert.cert_chain_pems[0].write_to_path(str(crt))
    cert.private_key_pem.write_to_path(str(key))
    port = free_port()
    env = {k: v for k, v in os.environ.items() if k != "RIG_DAQ_TOKEN"}
    server = subprocess.Popen([sys.executable, "-m", "rig_daq", "serve", "--sim", "--port", str(port), "--data-dir",
                               str(tmp_path / "runs"), "--tls-cert", str(crt), "--tls-key", str(key)], env=env,
                              stdout=subprocess.PIPE, text=True)
    try:
        link = next(found.group(1) for line in server.stdout
                    if (found := re.search(r"dashboard (https://\S+/#token=\S+)", line)))
        trust = ssl.create_default_context()
        ca.configure_trust(trust)
        for _ in range(100):                                              # until uvicorn has bound its port
            try:
                httpx.get(f"https://127.0.0.1:{port}/health", verify=trust)
                break
            except httpx.ConnectError:
                time.sleep(0.1)
        page, problems = watched(browser.new_context(ignore_https_errors=True))
        page.goto(link)
        page.wait_for_selector("#whoami:has-text('service-token (admin)')")
        page.wait_for_selector("#start-form select option", state="attached")
        assert page.url.startswith("https://") and problems == []
    finally:
        server.terminate()
        server.wait(timeout=60)

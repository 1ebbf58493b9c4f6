"""The Runs page and the compare view in headless Chromium, over a store of synthetic runs: filters,
sorting, paging, selection, a mailed compare link opened in a fresh context, h:mm axes, and the
compare table's figures equal to `rig-daq sql`'s."""

from __future__ import annotations

import json
import subprocess
import sys
from datetime import date, timedelta
from pathlib import Path

from rig_daq.store import settle
from rig_testdata.synth import synthesize_run
from tests.conftest import screenshot, until, watched
from tests.service.conftest import TOKEN, LiveServer

SHORT = 52   # beyond one page of 50
REASON = "PLC link lost for 5.0 s (no answer from 127.0.0.1:102: timed out); the safe stop ran on the PLC's watchdog"
LONG = {"long-a": ("dual-steel", 2500.0), "long-b": ("single-aluminium", 4000.0)}


def _store(data: Path) -> None:
    for i in range(SHORT):
        wheel = ("dual-steel", "single-aluminium")[i % 2]
        folder = synthesize_run(data, wheel, 1000.0 + 500 * (i % 4), free_roll_h=0.1, braking_h=0.2, step_s=60,
                                seed=i, rig="lab-a", run_id=f"short-{i:02d}")
        if i in (3, 8):   # drill runs: marked on the page, filtered on request; one with a long reason
            meta = json.loads((folder / "run.json").read_text())
            stopped = {"outcome": "aborted", "abort_reason": REASON} if i == 3 else {}
            (folder / "run.json").write_text(json.dumps({**meta, "drills": ["plc-drop@braking+1m"], **stopped}))
        assert settle(folder, None) is None
    for run_id, (wheel, power) in LONG.items():
        folder = synthesize_run(data, wheel, power, free_roll_h=0.5, braking_h=4.5, step_s=30, seed=7, rig="lab-b",
                                run_id=run_id)
        assert settle(folder, None) is None


def _sql(data: Path, query: str) -> list[dict]:
    done = subprocess.run([sys.executable, "-m", "rig_daq", "sql", query, "--store", str(data), "--json"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def _cells(page, selector: str, attribute: str = "data-value") -> list[str]:
    return page.eval_on_selector_all(selector, f"cells => cells.map(c => c.getAttribute('{attribute}'))")


def test_runs_page_filters_sorts_pages_and_compares(browser, tmp_path):  # noqa: F811
    data = tmp_path / "runs"
    data.mkdir()
    _store(data)
    with LiveServer(data, speed=2000.0) as server:
        page, problems = watched(browser.new_context(viewport={"width": 1400, "height": 1100}))
        page.goto(f"{server.url}/#token={TOKEN}")
        page.wait_for_selector("#live-view:not([hidden])")
        page.click("text=Runs")
        page.wait_for_selector("#runs-page:has-text('1–50 of 54')")
        assert len(page.query_selector_all("#runs tbody tr")) == 50
        page.click("#runs-next")
        page.wait_for_selector("#runs-page:has-text('51–54 of 54')")

        width = page.evaluate("document.documentElement.scrollWidth")
        assert width <= 1400, width
        heights = page.eval_on_selector_all("#runs tbody tr", "rows => rows.map(r => r.getBoundingClientRect().height)")
        assert max(heights) < 1.5 * min(heights), heights             # the long reason is one line, whole on hover
        assert page.get_attribute("#runs td.reason[title]", "title") == REASON
        screenshot(page, "runs.png", tmp_path, "the Runs page")
        page.select_option("#runs-filter select[name=wheel]", "single-aluminium")
        page.click("#runs-filter button[type=submit]")
        page.wait_for_selector("#runs-page:has-text('of 27')")      # 26 short ones and long-b
        assert page.text_content("#runs-count") == "(27 of 54 stored match)"
        linked = page.url                                             # the filter is in the address
        assert linked.endswith("#runs?wheel=single-aluminium"), linked
        other, _ = watched(browser.new_context())
        other.goto(f"{server.url}/#token={TOKEN}")
        other.wait_for_selector("#live-view:not([hidden])")
        other.goto(linked)
        other.wait_for_selector("#runs-page:has-text('of 27')")
        assert other.input_value("#runs-filter select[name=wheel]") == "single-aluminium"
        page.select_option("#runs-filter select[name=wheel]", "")
        page.fill("#runs-filter input[name=rig]", "LAB-B")             # a part of the name, any case
        page.click("#runs-filter button[type=submit]")
        page.wait_for_selector("#runs-page:has-text('1–2 of 2')")
        page.fill("#runs-filter input[name=rig]", "")
        page.select_option("#runs-filter select[name=wheel]", "single-aluminium")
        page.click("#runs-filter button[type=submit]")
        page.wait_for_selector("#runs-page:has-text('of 27')")
        assert set(page.eval_on_selector_all("#runs tbody tr td:nth-child(5)", "c => c.map(x => x.textContent)")) \
            == {"single-aluminium"}
        page.select_option("#runs-filter select[name=wheel]", "")
        page.select_option("#runs-filter select[name=drills]", "true")
        page.click("#runs-filter button[type=submit]")
        page.wait_for_selector("#runs-page:has-text('1–2 of 2')")
        assert page.text_content("#runs tbody").count("drill") == 2
        page.select_option("#runs-filter select[name=drills]", "")
        today = _sql(data, "SELECT CAST(min(started_utc) AS DATE) AS day FROM runs")[0]["day"]
        page.fill("#runs-filter input[name=since]", today)            # a date range: from today, then to yesterday
        page.click("#runs-filter button[type=submit]")
        page.wait_for_selector("#runs-page:has-text('1–50 of 54')")
        page.fill("#runs-filter input[name=since]", "")
        page.fill("#runs-filter input[name=until]", str(date.fromisoformat(today) - timedelta(days=1)))
        page.click("#runs-filter button[type=submit]")
        page.wait_for_selector("#runs-page:has-text('0–0 of 0')")
        page.fill("#runs-filter input[name=until]", today)             # "to" a day includes that day
        page.click("#runs-filter button[type=submit]")
        page.wait_for_selector("#runs-page:has-text('1–50 of 54')")

        page.click("#runs th[data-sort='shoe_max_c']")                # the hottest first
        until(page, "document.querySelector('#runs th.sorted')?.dataset.sort === 'shoe_max_c'")
        hottest = _sql(data, "SELECT run_id, shoe_max_c FROM runs ORDER BY shoe_max_c DESC LIMIT 1")[0]
        until(page, f"document.querySelector('#runs tbody tr')?.dataset.run === '{hottest['run_id']}'")

        for run_id in LONG:
            page.check(f"#runs input[data-run='lab-b/{run_id}']")
        page.wait_for_selector("#compare-selected:has-text('Compare selected (2)')")
        page.click("#compare-selected")
        page.wait_for_selector("#compare-plot[data-drawn='2']")
        assert "compare=" in page.url and "token" not in page.url
        ticks = page.get_attribute("#compare-plot", "data-ticks").split()
        assert ticks and all(t.endswith(":00") for t in ticks) and "4:00" in ticks, ticks   # whole hours, h:mm
        expected = {r["run_id"]: r for r in _sql(data, "SELECT * FROM runs WHERE rig = 'lab-b'")}
        for row in page.query_selector_all("#compare-table tbody tr"):
            assert "SIMULATED — not a test of a wheel" in row.text_content()   # synthetic runs, each row says so
            truth = expected[row.get_attribute("data-run")]
            for cell in row.query_selector_all("td[data-column]"):
                column, value = cell.get_attribute("data-column"), cell.get_attribute("data-value")
                want = truth[column]
                assert (value is None) == (want is None), (column, value, want)
                if want is not None:
                    assert (float(value) == want) if isinstance(want, float) else value == str(want), column
        page.select_option("#compare-channel", "tyre_avg_c")
        page.wait_for_selector("#compare-title:has-text('tyre avg (L1)')")
        assert "channel=tyre_avg_c" in page.get_attribute("#compare-link", "href") and "channel=tyre_avg_c" in page.url
        screenshot(page, "compare.png", tmp_path, "the compare view")

        mailed, mailed_problems = watched(browser.new_context())      # the link as mailed, in a fresh browser
        mailed.goto(f"{server.url}/?compare=long-a,lab-b/long-b,no-such-run&channel=tyre_avg_c#token={TOKEN}")
        mailed.wait_for_selector("#compare-plot[data-drawn='2']")
        mailed.wait_for_selector("#compare-title:has-text('tyre avg (L1)')")          # the link's channel
        assert "not in the store: no-such-run" in mailed.text_content("#compare-missing")
        assert "compare=long-a" in mailed.url and "token" not in mailed.url
        assert problems == [] and mailed_problems == []

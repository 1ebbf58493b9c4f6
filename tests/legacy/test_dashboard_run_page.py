"""An imported test on the dashboard like any run of ours, in headless Chromium: its run page, its
test report from the page, and the compare view of it beside the simulated test it came from."""

from __future__ import annotations

import hashlib
import io
import re
import shutil
from pathlib import Path

from pypdf import PdfReader

from rig_testdata.legacy_export import export_run
from tests.conftest import open_run_page, run_main, until, watched

from .conftest import import_args


def test_an_imported_test_opens_on_the_run_page_and_compares(served, browser, sim_runs: dict,  # noqa: F811
                                                             sim_map: Path, tmp_path: Path) -> None:
    base, link = served
    data_dir = tmp_path / "runs"   # the one `served` gave `rig-daq serve --data-dir`
    files = export_run(sim_runs["dual-steel"], tmp_path / "legacy", {"thermocouples": -3.0, "camera": 7.0})
    done = run_main(*import_args(files, "dual-steel", sim_map, data_dir, "--operator", "T. Ndlovu"))
    assert done.returncode == 0, done.stderr
    run_id = next(p.name for p in data_dir.iterdir() if p.name.endswith("-imported"))
    simulated = sim_runs["dual-steel"].name
    shutil.copytree(sim_runs["dual-steel"], data_dir / simulated)   # with its Parquet twins: in the catalog
    page, problems = watched(browser.new_context())
    page.goto(link)
    summary = open_run_page(page, run_id, "imported")
    assert "T. Ndlovu" in summary and "imported" in summary
    until(page, "Number(document.querySelector('#run-plot').dataset.rows) > 30")   # drawn from its files
    assert page.is_visible("#run-files a[data-file='thermocouples.csv']")
    with page.expect_download() as download:
        page.click("#run-exports button[data-export='report']")
    text = "".join(p.extract_text() for p in PdfReader(io.BytesIO(Path(download.value.path()).read_bytes())).pages)
    assert run_id in text and "Imported from the old rig's logs" in text and "dual-steel" in text
    assert "SIMULATED" not in text                                  # the old rig's wheel was tested
    for name in ("run.json", "plc.csv", "thermocouples.csv", "thermal.csv"):
        assert hashlib.sha256((data_dir / run_id / name).read_bytes()).hexdigest() in text, name

    token = re.search(r"#token=(\S+)", link).group(1)
    mailed, mailed_problems = watched(browser.new_context())
    mailed.goto(f"{base}/?compare={simulated},{run_id}#token={token}")
    mailed.wait_for_selector("#compare-plot[data-drawn='2']")
    sources = mailed.eval_on_selector_all("#compare-table td[data-column='source']", "c => c.map(x => x.textContent)")
    assert sorted(sources) == ["imported", "simulated"]
    shoe = mailed.eval_on_selector_all("#compare-table td[data-column='shoe_max_c']",
                                       "c => c.map(x => Number(x.dataset.value))")
    assert abs(shoe[0] - shoe[1]) < 3.0, shoe   # the same test, read back through the old rig's formats
    assert problems == [] and mailed_problems == []

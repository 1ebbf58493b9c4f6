"""An imported test on the dashboard's run page, in headless Chromium, like any run of ours."""

from __future__ import annotations

from pathlib import Path

from rig_testdata.legacy_export import export_run
from tests.service.test_dashboard import browser, open_run_page, served, watched  # noqa: F401  (fixtures)

from .conftest import import_args, run_cli


def test_an_imported_test_opens_on_the_run_page(served, browser, sim_runs: dict, sim_map: Path,  # noqa: F811
                                                tmp_path: Path) -> None:
    base, link = served
    data_dir = tmp_path / "runs"   # the one `served` gave `rig-daq serve --data-dir`
    files = export_run(sim_runs["dual-steel"], tmp_path / "legacy", {"thermocouples": -3.0, "camera": 7.0})
    done = run_cli(*import_args(files, "dual-steel", sim_map, data_dir, "--operator", "T. Ndlovu"))
    assert done.returncode == 0, done.stderr
    run_id = next(p.name for p in data_dir.iterdir() if p.name.endswith("-imported"))
    page, problems = watched(browser.new_context())
    page.goto(link)
    summary = open_run_page(page, run_id, "imported")
    assert "T. Ndlovu" in summary and "imported" in summary
    page.wait_for_function("Number(document.querySelector('#run-plot').dataset.rows) > 30")   # drawn from its files
    assert page.is_visible("#run-files a[data-file='thermocouples.csv']")
    assert problems == []

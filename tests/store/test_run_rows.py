"""The runs' rows held between catalog queries: a run added, changed or removed shows at once."""

from __future__ import annotations

import json
import shutil

from rig_daq.store import write_twins
from rig_daq.store.catalog import Catalog

from .conftest import synthetic


def _rows(root) -> dict[str, str]:
    with Catalog([root]) as catalog:
        return dict(catalog.query("SELECT run_id, operator FROM runs").rows)


def test_added_changed_and_removed_runs_show_in_the_next_query(tmp_path):
    data = tmp_path / "runs"
    first, second = synthetic(data, 2, "lab-a")
    assert _rows(data) == {first.name: "synthetic", second.name: "synthetic"}
    (third,) = synthetic(tmp_path / "more", 1, "lab-b")
    shutil.move(third, data / third.name)
    assert set(_rows(data)) == {first.name, second.name, third.name}          # a new run: read
    meta = json.loads((first / "run.json").read_text())
    (first / "run.json").write_text(json.dumps({**meta, "operator": "T. Ndlovu"}))
    write_twins(first)                                                        # its row made anew
    assert _rows(data)[first.name] == "T. Ndlovu"
    shutil.rmtree(second)
    assert set(_rows(data)) == {first.name, third.name}                       # a removed run: gone

"""Publishing finished runs to one store for several rigs: three short simulated tests from two
rigs, counted per rig by `rig-daq sql` with each run's maximum shoe temperature equal to its CSV's;
publishing twice changes nothing; a different run under the same id is refused naming both
checksums; a store that is not there never fails a test, and `rig-daq store sync` publishes later."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import pandas as pd
import pytest

from rig_daq.store import StoreError, checksum, publish
from tests.conftest import made_once, sim_run


@pytest.fixture(scope="module")
def published(tmp_path_factory):
    """Three simulated tests: two on rig A, one on rig B, each published to the one store at its end
    (made once for every worker: read only)."""
    with made_once(tmp_path_factory, "store-published") as (root, to_make):
        store = root / "store"
        if to_make:
            store.mkdir()
            runs = [sim_run(root / "rig-a", "rig-A", "--store", store),
                    sim_run(root / "rig-a", "rig-A", "--store", store, wheel="dual-steel", power=2500),
                    sim_run(root / "rig-b", "rig-B", "--store", store, wheel="single-steel", power=1000)]
            (root / "runs.json").write_text(json.dumps([str(r) for r in runs]))
    return store, [Path(r) for r in json.loads((root / "runs.json").read_text())]


def test_three_tests_from_two_rigs_in_one_store(published, cli):
    store, runs = published
    assert sorted(p.name for p in store.iterdir()) == ["rig=rig-A", "rig=rig-B"]
    out = cli("sql", "--store", store, "SELECT rig, count(*) AS runs FROM runs GROUP BY rig ORDER BY rig",
                  "--json")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout) == [{"rig": "rig-A", "runs": 2}, {"rig": "rig-B", "runs": 1}]
    out = cli("sql", "--store", store, "SELECT r.run_id, r.shoe_max_c, max(t.shoe_c) AS from_stream FROM runs r "
                  "JOIN thermocouples t USING (rig, run_id) GROUP BY ALL", "--json")
    rows = {r["run_id"]: r for r in json.loads(out.stdout)}
    for run in runs:
        expected = pd.read_csv(run / "thermocouples.csv")["shoe_c"].max()
        assert rows[run.name]["shoe_max_c"] == expected == rows[run.name]["from_stream"]
    table = cli("runs", "--store", store, "--where", "rig = 'rig-A'")
    assert table.returncode == 0 and sum(run.name in table.stdout for run in runs[:2]) == 2
    assert runs[2].name not in table.stdout


def test_publishing_twice_changes_nothing_and_a_different_run_under_its_id_is_refused(published, tmp_path):
    store, runs = published
    target = store / "rig=rig-A" / runs[0].name
    before = sorted((p.name, p.stat().st_mtime_ns) for p in target.iterdir())
    assert not publish(runs[0], store).copied
    assert sorted((p.name, p.stat().st_mtime_ns) for p in target.iterdir()) == before
    other = tmp_path / runs[0].name          # another rig calling itself rig-A, with a run of the same id
    shutil.copytree(runs[1], other)
    meta = json.loads((other / "run.json").read_text())
    (other / "run.json").write_text(json.dumps({**meta, "id": runs[0].name, "rig": "rig-A"}))
    with pytest.raises(StoreError) as info:
        publish(other, store)
    assert checksum(runs[0]) in str(info.value) and checksum(other) in str(info.value)
    assert sorted((p.name, p.stat().st_mtime_ns) for p in target.iterdir()) == before
    assert not [p for p in (store / "rig=rig-A").iterdir() if p.name.startswith(".")]


def test_a_store_out_of_reach_never_fails_a_test_and_sync_publishes_later(tmp_path, cli):
    share = tmp_path / "share"               # the lab's share, not mounted yet
    run = sim_run(tmp_path / "data", "rig-C", "--store", share)
    meta = json.loads((run / "run.json").read_text())
    assert meta["outcome"] in ("completed", "aborted") and (run / "run.parquet").exists()
    events = pd.read_csv(run / "events.csv")
    assert events["message"].str.startswith("not published:").sum() == 1
    assert not share.exists()
    share.mkdir()
    readonly = ["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(share)] if os.geteuid() == 0 else None
    if readonly is None:
        os.chmod(share, 0o500)               # the share mounted read-only (as root: a read-only tmpfs)
    else:
        subprocess.run(readonly, check=True, capture_output=True)
    try:
        out = cli("store", "sync", tmp_path / "data", "--store", share)
        assert out.returncode == 1 and "not published" in out.stderr and run.name in out.stderr
        assert not any(share.iterdir())
    finally:
        if readonly is None:
            os.chmod(share, 0o700)
        else:
            subprocess.run(["umount", str(share)], check=True)
    out = cli("store", "sync", tmp_path / "data", "--store", share)
    assert out.returncode == 0, out.stderr
    assert "1 runs published" in out.stdout and (share / "rig=rig-C" / run.name / "run.parquet").exists()
    again = cli("store", "sync", tmp_path / "data", "--store", share)
    assert again.returncode == 0 and "0 runs published" in again.stdout
    assert checksum(share / "rig=rig-C" / run.name) == checksum(run)


def test_bad_stores_and_queries_are_refused_clearly(tmp_path, cli):
    out = cli("sql", "--store", tmp_path / "nowhere", "SELECT 1")
    assert out.returncode == 2 and "does not exist" in out.stderr and "Traceback" not in out.stderr
    (tmp_path / "empty").mkdir()
    out = cli("sql", "--store", tmp_path / "empty", "SELEC count(*) FROM runs")
    assert out.returncode == 2 and "syntax error" in out.stderr.lower()
    out = cli("sql", "--store", tmp_path / "empty", "SELECT count(*) AS n FROM runs", "--json")
    assert out.returncode == 0 and json.loads(out.stdout) == [{"n": 0}]
    out = cli("run", "--sim", "--wheel", "dual-steel", "--power", "1000", "--out", tmp_path / "d", "--rig",
                  "no/slashes")
    assert out.returncode == 2 and "--rig = 'no/slashes'" in out.stderr

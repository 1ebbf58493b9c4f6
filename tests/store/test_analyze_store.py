"""`rig-daq analyze --store DIR --where …` picks its runs from the catalog, and on a real Dask
cluster (a scheduler and two workers on loopback) the workers read the stored Parquet files
themselves: the store's copies keep no CSVs here, and the fit equals the one from the rigs' CSVs."""

import json
import shutil

import pytest

from .conftest import synthetic

pytestmark = pytest.mark.usefixtures("compiled_fit")   # its fits anneal: on the session's one compile


@pytest.mark.long
def test_a_campaign_on_the_cluster_reads_the_stored_runs_on_its_workers(tmp_path, store, dask_scheduler, cli):
    address = dask_scheduler
    folders = synthetic(tmp_path / "rig-1", 4, "L1", store=store, hours=1.0) + \
        synthetic(tmp_path / "rig-2", 4, "L2", store=store, hours=1.0)
    for csv in store.glob("rig=*/*/*.csv"):      # the store's copies: Parquet (and run.json) only
        csv.unlink()
    (store / "rig=L1" / "x-not-a-run").mkdir()   # a stray folder is no run
    where = "source = 'synthetic' AND rig IN ('L1', 'L2')"
    picked = cli("runs", "--store", store, "--where", where, "--json")
    assert picked.returncode == 0 and len(json.loads(picked.stdout)) == 8
    stored = cli("analyze", "--store", store, "--where", where, "--method", "anneal", "--solutions", "1",
                     "--scheduler", address, "--out", tmp_path / "from-store", "--json")
    assert stored.returncode == 0, stored.stderr
    summary = json.loads(stored.stdout)
    workers = _workers(address)
    assert summary["store"]["read_by_worker"] in workers and len(summary["store"]["runs"]) == 8
    assert all(path.startswith(str(store)) for path in summary["store"]["runs"])
    for folder in folders:                         # the same runs from the rigs' own CSVs, no twins
        for twin in folder.glob("*.parquet"):
            twin.unlink()
    local = cli("analyze", *folders, "--method", "anneal", "--solutions", "1", "--scheduler", address,
                    "--out", tmp_path / "from-csv", "--json")
    assert local.returncode == 0, local.stderr
    assert json.loads(local.stdout)["campaign"]["best"] == summary["campaign"]["best"]
    shutil.rmtree(store / "rig=L1" / "x-not-a-run")
    none = cli("analyze", "--store", store, "--where", "wheel = 'dual-cfrp'", "--out", tmp_path / "none")
    assert none.returncode == 2 and "no stored run" in none.stderr and not (tmp_path / "none").exists()


def _workers(address: str) -> set[str]:
    from distributed import Client

    with Client(address, timeout=10) as client:
        return set(client.scheduler_info()["workers"])

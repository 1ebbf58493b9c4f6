"""Every finished run's CSVs get Parquet twins, read back here by pyarrow and checked equal to the
CSVs column by column, with units and the run's identity in their metadata; run.parquet holds the
run's key figures as the CSVs give them; a damaged twin is named with the way to rebuild it."""

import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from rig_daq.record import read_meta
from rig_daq.schema import FILES
from rig_daq.store import StoreError, write_twins
from rig_daq.store.catalog import Catalog
from tests.conftest import made_once, sim_run


@pytest.fixture(scope="module")
def tripped(tmp_path_factory):
    """A simulated test stopped by the brake limit after brake-on (single aluminium at 4 kW, the limit
    lowered), made once for every worker (read only: a test that damages it damages a copy)."""
    with made_once(tmp_path_factory, "store-tripped") as (data, to_make):
        if to_make:
            sim_run(data, "R7", "--brake-limit", "30", braking_h=0.1)
    return next(p for p in data.iterdir() if (p / "run.json").is_file())


def test_each_twin_read_back_by_pyarrow_equals_its_csv(tripped):
    for name, described in FILES.items():
        table = pq.read_table(tripped / name.replace(".csv", ".parquet"))
        csv = pd.read_csv(tripped / name)
        back = table.to_pandas()
        assert list(back.columns) == ["rig", "run_id", *csv.columns] and len(back) == len(csv)
        assert set(back["rig"]) <= {"R7"} and set(back["run_id"]) <= {tripped.name}
        for c in described.columns:
            a, b = csv[c.name], back[c.name]
            if c.dtype == "float64":
                np.testing.assert_array_equal(a.to_numpy(float), b.to_numpy(float), err_msg=f"{name}.{c.name}")
            elif c.dtype == "bool":
                assert (a.astype(bool) == b.astype(bool)).all(), f"{name}.{c.name}"
            else:
                assert a.fillna("").astype(str).tolist() == b.fillna("").astype(str).tolist(), f"{name}.{c.name}"
            field = table.schema.field(c.name)
            assert field.metadata[b"unit"].decode() == c.unit and field.metadata[b"description"]
        identity = json.loads(table.schema.metadata[b"rig_daq.run"])
        assert identity["id"] == tripped.name and identity["rig"] == "R7" and identity["outcome"] == "aborted"
        assert pq.ParquetFile(tripped / name.replace(".csv", ".parquet")).metadata.row_group(0).column(0) \
            .compression == "ZSTD"


def test_the_run_row_holds_the_key_figures_the_csvs_give(tripped):
    row = pq.read_table(tripped / "run.parquet").to_pylist()[0]
    meta = read_meta(tripped).as_json()
    tcs, thermal, plc = (pd.read_csv(tripped / n) for n in ("thermocouples.csv", "thermal.csv", "plc.csv"))
    assert row["rig"] == "R7" and row["run_id"] == tripped.name and row["outcome"] == "aborted"
    assert row["plant"] == "lumped" == meta["plant"]    # a simulated run's plant, to query by
    assert row["limit_tripped"] == "brake" and "brake temperature" in meta["abort_reason"]
    assert row["shoe_max_c"] == tcs["shoe_c"].max() and row["tyre_avg_max_c"] == thermal["tyre_avg_c"].max()
    brake_on = plc.loc[plc["phase"] == "braking", "t_s"].iloc[0]
    assert row["limit_trip_after_brake_on_s"] == pytest.approx(meta["abort_t_s"] - brake_on, abs=0.11)
    assert row["free_roll_power_w"] == meta["setpoints"]["free_roll_power_w"]
    assert row["rows_thermocouples"] == len(tcs) and row["brake_limit_c"] == 30.0


def test_a_damaged_twin_is_named_with_how_to_rebuild_it(tmp_path, tripped, cli):
    import shutil

    copy = tmp_path / "data" / tripped.name
    shutil.copytree(tripped, copy)
    damaged = copy / "plc.parquet"
    damaged.write_bytes(damaged.read_bytes()[: damaged.stat().st_size // 2])
    other = tmp_path / "data" / "other-run"      # a sound run beside it: the damaged one costs only itself
    shutil.copytree(tripped, other)
    (other / "run.json").write_text((other / "run.json").read_text().replace(tripped.name, "other-run"))
    write_twins(other)
    out = cli("sql", "--store", tmp_path / "data", "SELECT count(*) FROM plc")
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-1] == str(len(pd.read_csv(other / "plc.csv")))
    (hint,) = [line for line in out.stderr.splitlines() if "warning:" in line]
    assert f"run {tripped.name} left out" in hint
    command = hint.split("rig-daq ", 2)[-1].rstrip(")").split()   # the hint's command, run as written
    assert command[:2] == ["store", "rebuild"], hint
    assert cli(*command).returncode == 0
    shutil.rmtree(other)
    with Catalog([tmp_path / "data"]) as catalog:
        assert catalog.query("SELECT count(*) FROM plc").rows == [[len(pd.read_csv(copy / "plc.csv"))]]


def test_a_run_folder_missing_a_csv_or_still_running_is_refused(tmp_path, tripped):
    import shutil

    copy = tmp_path / tripped.name
    shutil.copytree(tripped, copy)
    (copy / "loadcell.csv").unlink()
    with pytest.raises(StoreError, match="loadcell.csv: missing"):
        write_twins(copy)
    meta = json.loads((copy / "run.json").read_text())
    (copy / "run.json").write_text(json.dumps({**meta, "outcome": "running"}))
    with pytest.raises(StoreError, match="still running"):
        write_twins(copy)


def test_sync_never_publishes_a_broken_parquet_file(tmp_path, tripped, cli):
    """A twin damaged after it was made (newer than its CSV, so it looks fresh) is made anew before
    the run is published: the store only ever gets files that open with the schema's columns and rows."""
    import shutil

    from rig_daq.store.twins import twin_problems

    data, store = tmp_path / "data", tmp_path / "store"
    store.mkdir()
    copy = data / tripped.name
    shutil.copytree(tripped, copy)
    damaged = copy / "thermocouples.parquet"
    damaged.write_bytes(damaged.read_bytes()[:100])
    assert twin_problems(copy) and "cannot be read" in twin_problems(copy)[0]
    done = cli("store", "sync", data, "--store", store)
    assert done.returncode == 0, done.stderr
    (published,) = [p for p in store.glob("rig=*/*") if p.is_dir()]
    assert twin_problems(published) == []
    with Catalog([store]) as catalog:
        result = catalog.query("SELECT count(*) FROM thermocouples")
        assert result.rows == [[len(pd.read_csv(copy / "thermocouples.csv"))]] and result.warnings == []

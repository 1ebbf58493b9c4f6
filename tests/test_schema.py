"""The run folder described once (rig_daq/schema.py): a real run's files against `rig-daq schema
--json`, README's section rendered from it, run.json's keys held to RunMeta, and folders written
before schema_version still read."""

import json
import pathlib

import pandas as pd
import pytest

from drivers.s7.dbmap import MEASUREMENTS
from rig_daq import schema
from rig_daq.record import RunRecord, read_csv, read_meta
from rig_daq.runfolder import COLUMNS, RunFolder
from rig_daq.schema import RunMeta
from tests.conftest import rig_daq

ROOT = pathlib.Path(__file__).resolve().parents[1]




def test_schema_json_describes_every_column_of_a_real_run(completed):
    out = rig_daq("schema", "--json")
    assert out.returncode == 0, out.stderr
    described = json.loads(out.stdout)
    assert set(described) >= {"files", "run_json"}
    csvs = sorted(p.name for p in completed.glob("*.csv"))
    assert csvs == sorted(described["files"])
    for name in csvs:
        header = list(pd.read_csv(completed / name, nrows=0).columns)
        columns = described["files"][name]
        assert header == [c["name"] for c in columns], f"{name} writes a column the schema lacks, or misses one"
        for c in columns:
            assert set(c) >= {"name", "unit", "dtype", "description"} and c["description"]
            if c["dtype"] == "float64":
                assert c["unit"], f"{name}.{c['name']} is a number without a unit"
    frame = pd.read_csv(completed / "plc.csv")
    for c in described["files"]["plc.csv"]:   # each dtype is what pandas reads back
        if c["dtype"] == "float64":
            assert pd.api.types.is_float_dtype(frame[c["name"]]) or frame[c["name"]].isna().all()
        if c["dtype"] == "bool":
            assert set(frame[c["name"]].unique()) <= {0, 1}


def test_run_json_carries_the_schema_version_and_only_described_keys(completed):
    meta = json.loads((completed / "run.json").read_text())
    assert meta["schema_version"] == schema.SCHEMA_VERSION == 3
    assert meta["source"] == "simulated"
    assert set(meta) <= set(RunMeta.keys())
    described = json.loads(rig_daq("schema", "--json").stdout)["run_json"]
    assert set(meta) <= set(described) and all(d["description"] for d in described.values())


def test_plc_columns_come_from_the_db12_map():
    plc = schema.FILES["plc.csv"]
    logged = [f for f in MEASUREMENTS.fields if f.name in plc.names]
    assert [f.name for f in logged] == [n for n in plc.names if n in MEASUREMENTS.names]
    for f in logged:
        column = plc.column(f.name)
        assert column.unit == f.unit and column.description == f.doc and f"DB12 RIG_ACT.{f.name}" in column.origin
    assert COLUMNS["plc.csv"] == plc.names


def test_a_key_or_a_column_the_schema_lacks_is_refused(tmp_path):
    folder = RunFolder.create(tmp_path, RunMeta(id="r1", wheel="dual-steel"))
    with pytest.raises(KeyError, match="run.json has no key colour"):
        folder.save(colour="red")
    assert "colour" not in read_meta(folder.path).as_json()
    folder.finish("completed")
    with pytest.raises(KeyError, match="plc.csv has no column 'colour'"):
        read_csv(folder.path, "plc.csv", ("t_s", "colour"))
    with pytest.raises(TypeError):
        RunMeta(id="r2", colour="red")


def test_every_device_reads_what_it_describes(tmp_path):
    from rig_daq.acquisition import devices
    from rig_daq.rig.simulated import simulated_rig

    with simulated_rig(wheel="dual-steel") as io:
        for device in devices(io, io.clock.now()):
            described = device.describe()
            assert described and set(described) >= {"t_s", "utc"}
            for _ in range(700):   # the camera exports every 30 s of simulated time
                io.clock.sleep(0.1)
                rows = [r.row for r in device.read(0.0) if r.row is not None]
                if rows:
                    break
            assert rows, f"{device.file} gave no row in 70 s"
            written = set(rows[0]) & set(schema.FILES[device.file].names) - {"t_s", "utc"}   # the loop stamps those
            assert written == set(described) - {"t_s", "utc"} - ({"phase", "braking_power_w", "free_roll_power_w"}
                                                                  if device.file == "plc.csv" else set())


def test_readme_shows_the_run_folder_as_the_schema_describes_it():
    assert schema.markdown() in (ROOT / "README.md").read_text()


def test_a_folder_written_before_the_schema_still_reads(tmp_path):
    old = tmp_path / "20240101T000000Z-dual-steel-2500W"
    old.mkdir()
    (old / "run.json").write_text(json.dumps({"id": old.name, "wheel": "dual-steel", "outcome": "completed",
                                              "clock": "simulated", "setpoints": {"braking_power_w": 2500}}))
    (old / "plc.csv").write_text("t_s,utc,phase,speed_kmh\n1.000,2024-01-01T00:00:01.000Z,checks,0.0000\n")
    meta = read_meta(old)
    assert meta.schema_version == 1 and meta.source == "simulated" and meta.rig == "unnamed"
    assert meta.setpoints.braking_power_w == 2500 and meta.limits.brake_c is None and meta.started_by is None
    frame = RunRecord(old).stream("plc.csv", ("t_s", "speed_kmh", "driving_power_w"))
    assert list(frame.columns) == ["t_s", "speed_kmh", "driving_power_w"] and frame["driving_power_w"].isna().all()


def test_a_version_2_folder_reads_its_people_as_a_name_and_a_role(tmp_path):
    """Version 2 wrote "name (role)" as one string; version 3 writes a name and a role apart."""
    old = tmp_path / "v2"
    old.mkdir()
    (old / "run.json").write_text(json.dumps({"id": "v2", "schema_version": 2, "source": "simulated", "rig": "a",
                                              "started_by": "t.ndlovu (operator)", "aborted_by": "otto",
                                              "future_key": [1, 2]}))
    meta = read_meta(old)
    assert meta.started_by == schema.Person("t.ndlovu", "operator") and meta.aborted_by == schema.Person("otto")
    written = meta.as_json()
    assert written["started_by"] == {"name": "t.ndlovu", "role": "operator"}
    assert written["future_key"] == [1, 2]   # a newer writer's key is kept when the file is written again
    (old / "run.json").write_text(json.dumps({"id": "v2", "limits": "hot"}))
    assert read_meta(old) is None   # a run.json whose tables are not tables is not read as a run

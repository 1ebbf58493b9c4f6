"""Exports and the report over REST, as the run page asks for them, with the same refusals."""

from __future__ import annotations

import io
import json
import shutil
import zipfile

import numpy as np
import pyarrow.parquet as pq
from asammdf import MDF
from pypdf import PdfReader

from rig_daq.record import read_csv
from tests.service.conftest import LiveServer


def test_exports_and_the_report_over_rest(completed, tmp_path):
    data = tmp_path / "runs"
    data.mkdir()
    shutil.copytree(completed, data / completed.name)
    broken = data / "broken"
    shutil.copytree(completed, broken)
    (broken / "thermal.csv").unlink()
    run_id = completed.name
    with LiveServer(data, speed=2000.0) as server, server.client() as api:
        running = data / "still-running"   # after the start, which marks a run left running "interrupted"
        shutil.copytree(completed, running)
        meta = json.loads((running / "run.json").read_text())
        (running / "run.json").write_text(json.dumps({**meta, "id": "still-running", "outcome": "running"}))
        mf4 = api.get(f"/runs/{run_id}/export", params={"format": "mdf4"})
        assert mf4.status_code == 200 and f'filename="{run_id}.mf4"' in mf4.headers["content-disposition"]
        (tmp_path / "got.mf4").write_bytes(mf4.content)
        with MDF(tmp_path / "got.mf4") as mdf:
            shoe = mdf.get("shoe_c")
            csv = read_csv(completed, "thermocouples.csv")
            assert np.array_equal(shoe.samples, csv["shoe_c"].to_numpy(), equal_nan=True) and shoe.unit == "°C"

        parquet = api.get(f"/runs/{run_id}/export", params={"format": "parquet"})
        assert parquet.status_code == 200
        with zipfile.ZipFile(io.BytesIO(parquet.content)) as archive:
            plc = pq.read_table(io.BytesIO(archive.read(f"{run_id}/plc.parquet"))).to_pandas()
        assert np.array_equal(plc["t_s"], read_csv(completed, "plc.csv")["t_s"])

        zipped = api.get(f"/runs/{run_id}/export", params={"format": "csv-zip", "images": "false"})
        with zipfile.ZipFile(io.BytesIO(zipped.content)) as archive:
            assert archive.read(f"{run_id}/events.csv") == (completed / "events.csv").read_bytes()
            assert not any("/camera/" in n for n in archive.namelist())

        report = api.get(f"/runs/{run_id}/report")
        assert report.status_code == 200 and report.headers["content-type"] == "application/pdf"
        text = "".join(p.extract_text() for p in PdfReader(io.BytesIO(report.content)).pages)
        assert run_id in text and "completed" in text

        assert api.get(f"/runs/{run_id}/export", params={"format": "xls"}).status_code == 422
        assert api.get("/runs/no-such-run/export", params={"format": "mdf4"}).status_code == 404
        refused = api.get("/runs/still-running/report")
        assert refused.status_code == 409 and "still running" in refused.json()["detail"]
        missing = api.get("/runs/broken/export", params={"format": "mdf4"})
        assert missing.status_code == 422 and "thermal.csv: missing" in missing.json()["detail"]

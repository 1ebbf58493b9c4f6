"""csv-zip and Parquet read back equal to the folder, the PDF report read back by pypdf, and every
bad input refused with nothing half-written left behind."""

from __future__ import annotations

import hashlib
import json
import shutil
import zipfile
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from pypdf import PdfReader

from rig_daq.record import read_csv
from rig_daq.schema import FILES
from rig_daq.store.twins import twin_name

from .conftest import record_files, rig_daq, same_values


def test_csv_zip_holds_the_folder_byte_for_byte(completed, tmp_path, cli):
    assert cli("export", completed, "--format", "csv-zip", "--out", tmp_path / "a.zip")[0] == 0
    expected = {f"{completed.name}/{p.relative_to(completed).as_posix()}": p.read_bytes()
                for p in record_files(completed)}
    with zipfile.ZipFile(tmp_path / "a.zip") as archive:
        assert archive.testzip() is None
        assert {n: archive.read(n) for n in archive.namelist()} == expected
    assert any("/camera/" in name for name in expected)
    code, _, err = cli("export", completed, "--format", "csv-zip", "--no-images", "--out", tmp_path / "b.zip")
    assert code == 0, err
    with zipfile.ZipFile(tmp_path / "b.zip") as archive:
        assert sorted(archive.namelist()) == sorted(n for n in expected if "/camera/" not in n)


def test_parquet_reads_back_equal_to_the_csvs(completed, tmp_path, cli):
    code, _, err = cli("export", completed, "--format", "parquet", "--out", tmp_path / "pq")
    assert code == 0, err
    for name, described in FILES.items():
        table = pq.read_table(tmp_path / "pq" / twin_name(name))
        back, csv = table.to_pandas(), read_csv(completed, name)
        for column in described.columns:
            assert same_values(csv[column.name], back[column.name], column.dtype), column.name
            assert table.schema.field(column.name).metadata[b"unit"].decode() == column.unit
    identity = json.loads(pq.read_schema(tmp_path / "pq" / "plc.parquet").metadata[b"rig_daq.run"])
    assert identity["id"] == completed.name and not (tmp_path / "pq" / "run.json").exists()   # not a run folder


def _text(pdf: Path) -> str:
    return "\n".join(page.extract_text() for page in PdfReader(pdf).pages)


BLOCKS = ("TEST ITEM", "Serial/specimen", "PROCEDURE AND LIMITS", "Limits: brake (shoe)", "CONDITIONS",
          "Ambient (the cold junction): start", "INSTRUMENTS", "Thermocouples", "Thermal camera", "Load cell",
          "Calibration", "RESULTS", "shoe maximum", "VERDICT", "REMARKS", "SIGN-OFF", "Tested by", "Checked by",
          "Approved by", "The thermal model at brake-on", "The camera's last image: camera/")


@pytest.mark.parametrize("which", ["completed", "aborted"])
def test_the_report_is_a_lab_report_with_its_manifest(which, request, tmp_path, cli):
    """Each block of a test lab's report, "page n of N" and the simulated banner on every page, the
    verdict in words, the clocks explained; every file of the run in a manifest `sha256sum -c`
    checks, the CSVs', run.json's and the manifest's sha256 in the PDF; its pages as images."""
    import subprocess

    import pypdfium2

    from tests.conftest import shots_folder

    folder = request.getfixturevalue(which)
    meta = json.loads((folder / "run.json").read_text())
    out = tmp_path / f"{which}.pdf"
    code, said, err = cli("report", folder, "--out", out)
    assert code == 0 and f"report: {out}" in said, err
    pages = [page.extract_text() for page in PdfReader(out).pages]
    text = "\n".join(pages)
    for n, page in enumerate(pages, 1):
        assert f"page {n} of {len(pages)}" in page and f"TR-lab-a-{meta['id']}" in page, n
        assert "SIMULATED — not a test of a wheel" in page, n        # a simulated run says so on every page
    for block in BLOCKS:
        assert block in text, block
    assert "The simulator's clock:" in text and "of wall time" in text
    assert "W per °C of tyre" in text and "W/°C per °C" not in text
    if which == "aborted":
        assert "Stopped by the brake limit" in text and meta["abort_reason"] in text and "brake limit 40 °C" in text
    else:
        assert "Completed the protocol" in text and "T. Ndlovu" in text
    manifest = tmp_path / f"{which}.MANIFEST.sha256"
    listed = manifest.read_text().splitlines()
    assert sorted(line.split("  ", 1)[1] for line in listed) == \
        sorted(f"{folder.name}/{p.relative_to(folder).as_posix()}" for p in record_files(folder))
    assert any("/camera/" in line for line in listed)
    checked = subprocess.run(["sha256sum", "-c", str(manifest)], cwd=folder.parent, capture_output=True, text=True)
    assert checked.returncode == 0 and checked.stdout.count(": OK") == len(listed), checked.stdout
    assert hashlib.sha256(manifest.read_bytes()).hexdigest() in text
    for path in record_files(folder):
        if path.parent == folder:                                     # the CSVs, run.json, run.log
            assert hashlib.sha256(path.read_bytes()).hexdigest() in text, path.name
    assert len(pages) <= 8                                            # not 14 of 18 pages of checksums
    assert PdfReader(out).metadata.title.endswith(meta["id"])
    shots = shots_folder(tmp_path)
    for n, page in enumerate(pypdfium2.PdfDocument(out), 1):      # every page, as an image
        image = page.render(scale=0.9).to_pil()
        assert image.convert("L").getextrema()[0] < 100              # something dark drawn on it
        image.save(shots / f"report-{which}-{n}.png")


def test_bad_input_is_refused_and_leaves_nothing(completed, tmp_path, cli):
    unknown = rig_daq("export", completed, "--format", "xls", "--out", tmp_path / "x")   # as a shell runs it
    assert unknown.returncode == 2 and "invalid choice: 'xls'" in unknown.stderr

    broken = tmp_path / "broken"
    shutil.copytree(completed, broken)
    (broken / "loadcell.csv").unlink()
    for command in (["export", broken, "--format", "mdf4", "--out", tmp_path / "b.mf4"],
                    ["report", broken, "--out", tmp_path / "b.pdf"]):
        code, _, err = cli(*command)
        assert code == 2 and f"{broken / 'loadcell.csv'}: missing" in err, err

    running = tmp_path / "running"
    shutil.copytree(completed, running)
    meta = json.loads((running / "run.json").read_text())
    (running / "run.json").write_text(json.dumps({**meta, "outcome": "running", "ended_utc": None}))
    code, _, err = cli("export", running, "--format", "csv-zip", "--out", tmp_path / "r.zip")
    assert code == 2 and "is still running; exports, reports and the store read finished runs" in err

    blocked = tmp_path / "a-file"
    blocked.write_text("not a folder")
    code, _, err = cli("export", completed, "--format", "mdf4", "--out", blocked / "x.mf4")
    assert code == 2 and f"{blocked} is not a folder" in err, err   # refused before anything is written
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file", "broken", "running"]   # nothing made


def test_a_full_disk_leaves_no_half_written_export(completed, small_disk, cli):
    disk = small_disk(0.04)   # 40 kB: each of these is larger
    for command in (["export", completed, "--format", "csv-zip", "--out", disk / "run.zip"],
                    ["export", completed, "--format", "parquet", "--out", disk / "pq"],
                    ["report", completed, "--out", disk / "report.pdf"]):
        code, _, err = cli(*command)
        assert code == 1 and "No space left on device" in err and "nothing was written" in err, err
        assert list(disk.iterdir()) == [], list(disk.iterdir())


def test_without_out_the_export_goes_to_the_current_folder_not_among_the_runs(completed, tmp_path, cli,
                                                                               monkeypatch):
    monkeypatch.chdir(tmp_path)
    before = sorted(completed.parent.iterdir())
    for command in (["export", completed, "--format", "mdf4"], ["export", completed, "--format", "parquet"],
                    ["report", completed]):
        code, out, err = cli(*command)
        assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        f"{completed.name}{suffix}" for suffix in (".mf4", "-parquet", "-report.pdf", "-report.MANIFEST.sha256"))
    assert sorted(completed.parent.iterdir()) == before

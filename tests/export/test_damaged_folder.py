"""A run folder damaged by hand, read by every reader the same way: a cut header, a column the schema
lacks, text that is not UTF-8 and a value that is not a number are refused naming the file (exit 2,
or 422 over REST); a last row cut mid-write is left out with a warning, never a row of NaN; no export
comes out silently smaller."""

from __future__ import annotations

import shutil
import warnings
from pathlib import Path

import pytest

from rig_daq.record import PartialRowWarning, RunFolderError, read_csv
from tests.conftest import rig_daq


@pytest.fixture
def copy(completed: Path, tmp_path: Path) -> Path:
    folder = tmp_path / "data" / completed.name
    shutil.copytree(completed, folder)
    return folder


def damage(folder: Path, how: str) -> str:
    """Damage one file of ``folder`` as ``how`` says; the words the refusal must hold."""
    path = folder / "thermocouples.csv"
    text = path.read_bytes()
    if how == "cut header":
        path.write_bytes(text[:9])
        return "thermocouples.csv: its header is cut"
    if how == "unknown column":
        path.write_bytes(text.replace(b"shoe_c", b"shoe_x", 1))
        return "its header names column 'shoe_x'"
    if how == "not utf-8":
        lines = text.split(b"\n")
        lines[5] = lines[5].replace(b",ok", b",\xff\xfe", 1)
        path.write_bytes(b"\n".join(lines))
        return "thermocouples.csv: not UTF-8"
    if how == "not a number":
        lines = text.split(b"\n")
        head = lines[0].split(b",")
        cells = lines[3].split(b",")
        cells[head.index(b"shoe_c")] = b"hot"
        lines[3] = b",".join(cells)
        path.write_bytes(b"\n".join(lines))
        return "column shoe_c has 'hot' at data row 3"
    raise AssertionError(how)


HOW = ("cut header", "unknown column", "not utf-8", "not a number")


@pytest.mark.parametrize("how", HOW)
@pytest.mark.parametrize("command", [["report"], ["export", "--format", "mdf4"], ["export", "--format", "parquet"]])
def test_every_reader_refuses_a_damaged_file_naming_it(cli, copy, tmp_path, how, command):
    words = damage(copy, how)
    out = tmp_path / "out"
    out.mkdir()
    code, _, err = cli(command[0], copy, *command[1:], "--out", out)
    assert code == 2 and words in err, err
    assert "Traceback" not in err and list(out.iterdir()) == []             # nothing written, not a smaller one


def test_the_store_and_the_service_name_the_damaged_file(completed, tmp_path):
    """Each damage in a copy of its own, all served by one service."""
    from rig_daq.store import settle
    from tests.service.conftest import LiveServer

    data = tmp_path / "data"
    damaged = {}
    for i, how in enumerate(HOW):
        copy = data / f"{completed.name}-{i}"
        shutil.copytree(completed, copy)
        damaged[copy.name] = damage(copy, how).split(": ")[-1]
        assert damaged[copy.name] in settle(copy, None)                    # the store says it, never raises
    with LiveServer(data, speed=2000.0) as server, server.client() as client:
        for run, words in damaged.items():
            for path in (f"/runs/{run}/series", f"/runs/{run}/export?format=mdf4", f"/runs/{run}/report"):
                answer = client.get(path)
                assert answer.status_code == 422 and words in answer.text, (path, answer.text)
                assert str(data) not in answer.text


def test_a_cut_last_row_is_left_out_with_a_warning(copy, tmp_path):
    path = copy / "thermocouples.csv"
    whole = read_csv(copy, "thermocouples.csv")
    path.write_bytes(path.read_bytes()[:-7])                                # the last row cut mid-write
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        cut = read_csv(copy, "thermocouples.csv")
    assert [w.category for w in said] == [PartialRowWarning]
    assert len(cut) == len(whole) - 1 and not cut.iloc[-1].isna().all()
    assert cut.equals(whole.iloc[:-1])
    path.write_bytes(path.read_bytes().rsplit(b"\n", 1)[0] + b"\n9999.9,2026-12-19T00:00:00.000Z,-")   # cut in a number
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        assert read_csv(copy, "thermocouples.csv").equals(whole.iloc[:-1])
    assert [w.category for w in said] == [PartialRowWarning]
    done = rig_daq("export", copy, "--format", "parquet", "--out", tmp_path)   # its own process: its stderr
    assert done.returncode == 0 and "rig-daq export: warning:" in done.stderr, done.stderr
    assert "last row was cut" in done.stderr and "Traceback" not in done.stderr


def test_a_damaged_file_is_a_runfolder_error_with_a_short_name(copy):
    damage(copy, "cut header")
    with pytest.raises(RunFolderError) as refused:
        read_csv(copy, "thermocouples.csv")
    assert refused.value.short.startswith(f"{copy.name}/thermocouples.csv: ")

"""`--out` of `rig-daq export` and `rig-daq report`: a writer never removes or replaces what it did
not write. An existing folder is written inside, an existing file is refused unless --force, the
run folder itself is never a target, a missing folder is an error, and a link in a run folder is
never followed into an export."""

from __future__ import annotations

import os
import shutil
import zipfile
from pathlib import Path

import pytest

from rig_daq.runfolder import OURS, NotOurs, replace_atomically


@pytest.fixture
def lab(completed: Path, tmp_path: Path) -> Path:
    """A lab's folder with a run in it and a file of the lab's beside it."""
    lab = tmp_path / "lab"
    lab.mkdir()
    shutil.copytree(completed, lab / completed.name)
    (lab / "notes.txt").write_text("the lab's own notes\n")
    return lab


def listing(folder: Path) -> dict[str, int]:
    return {str(p.relative_to(folder)): p.stat().st_size for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("fmt, suffix", [("csv-zip", ".zip"), ("mdf4", ".mf4"), ("parquet", "-parquet")])
def test_out_an_existing_folder_writes_inside_it_and_deletes_nothing(cli, lab, fmt, suffix, monkeypatch):
    run = next(p for p in lab.iterdir() if p.is_dir())
    before = listing(lab)
    monkeypatch.chdir(run)
    code, out, err = cli("export", ".", "--format", fmt, "--out", "..")   # from inside the run: the lab folder
    assert code == 0, err
    made = lab / (run.name + suffix)
    assert made.exists() and str(made.name) in out
    after = listing(lab)
    assert {k: v for k, v in after.items() if k in before} == before     # every file of the lab's still there
    code, _, err = cli("export", ".", "--format", fmt, "--out", "..")
    assert code == 2 and "exists" in err and "--force" in err            # not replaced without --force
    code, _, err = cli("export", ".", "--format", fmt, "--out", "..", "--force")
    assert code == 0, err
    assert listing(run) == {k.split("/", 1)[1]: v for k, v in before.items() if k.startswith(run.name + "/")}


@pytest.mark.parametrize("command", [["export", "--format", "csv-zip"], ["export", "--format", "mdf4"],
                                     ["export", "--format", "parquet"], ["report"]])
def test_out_inside_the_run_folder_is_refused(cli, lab, command):
    run = next(p for p in lab.iterdir() if p.is_dir())
    before = listing(run)
    for out in (run, run / "camera", run / "x.zip"):
        code, _, err = cli(command[0], run, *command[1:], "--out", out)
        assert code == 2 and "inside the run folder" in err, (out, err)
    assert listing(run) == before and (run / "run.json").is_file()


def test_a_folder_or_file_not_ours_is_never_replaced(cli, lab, tmp_path):
    run = next(p for p in lab.iterdir() if p.is_dir())
    theirs = tmp_path / "theirs-parquet"
    theirs.mkdir()
    (theirs / "keep.txt").write_text("a lab's file")
    code, _, err = cli("export", run, "--format", "parquet", "--out", theirs / "x", "--force")
    assert code == 0, err                                              # an existing folder: written inside
    assert (theirs / "keep.txt").read_text() == "a lab's file"
    code, _, err = cli("export", run, "--format", "parquet", "--out", theirs / "x", "--force")
    assert code == 0 and (theirs / "x" / OURS).is_file()               # ours (marked): replaced with --force
    (theirs / "x" / OURS).unlink()                                     # no longer carries our mark
    code, _, err = cli("export", run, "--format", "parquet", "--out", theirs / "x", "--force")
    assert code == 0 and (theirs / "x" / (run.name + "-parquet")).is_dir()   # a folder: inside, as ever
    # the atomic replace itself: a folder without the mark, or a link, is in the way and stays
    (theirs / "y").mkdir()
    (theirs / "y" / "keep.txt").write_text("keep")
    with pytest.raises(NotOurs, match="did not write"):
        replace_atomically(theirs / "y", lambda tmp: tmp.mkdir(), folder=True)
    with pytest.raises(NotOurs, match="is a folder"):
        replace_atomically(theirs / "y", lambda tmp: tmp.write_text("x"))
    os.symlink(theirs / "y" / "keep.txt", theirs / "link.json")
    with pytest.raises(NotOurs, match="is a link"):
        replace_atomically(theirs / "link.json", lambda tmp: tmp.write_text("x"))
    assert (theirs / "y" / "keep.txt").read_text() == "keep" and os.path.islink(theirs / "link.json")
    assert sorted(p.name for p in (theirs).iterdir()) == ["keep.txt", "link.json", "x", "y"]   # no leftovers


def test_bad_out_paths_are_usage_errors(cli, lab, tmp_path):
    run = next(p for p in lab.iterdir() if p.is_dir())
    code, _, err = cli("export", run, "--format", "csv-zip", "--out", "")
    assert code == 2 and "is empty" in err
    code, _, err = cli("report", run, "--out", "")
    assert code == 2 and "is empty" in err
    missing = tmp_path / "nonexistent" / "dir" / "x.zip"
    code, _, err = cli("export", run, "--format", "csv-zip", "--out", missing)
    assert code == 2 and "is not a folder: make it first" in err
    assert not (tmp_path / "nonexistent").exists()
    code, _, err = cli("report", run, "--out", tmp_path / "nonexistent" / "r.pdf")
    assert code == 2 and not (tmp_path / "nonexistent").exists()
    (tmp_path / "exists.pdf").write_text("someone's PDF")
    code, _, err = cli("report", run, "--out", tmp_path / "exists.pdf")
    assert code == 2 and "exists" in err and (tmp_path / "exists.pdf").read_text() == "someone's PDF"


def test_a_link_in_the_run_folder_is_not_followed_and_entries_come_from_the_folders_name(cli, lab, tmp_path):
    run = next(p for p in lab.iterdir() if p.is_dir())
    secret = tmp_path / "users.json"
    secret.write_text('{"key": "the users file"}')
    os.symlink(secret, run / "camera" / "IR_9999.jpg")
    os.symlink(tmp_path, run / "camera" / "elsewhere")
    meta = (run / "run.json").read_text()
    assert f'"id": "{run.name}"' in meta
    (run / "run.json").write_text(meta.replace(f'"id": "{run.name}"', '"id": "../../climb"'))
    code, _, err = cli("export", run, "--format", "csv-zip", "--out", tmp_path / "a.zip")
    assert code == 0, err
    with zipfile.ZipFile(tmp_path / "a.zip") as archive:
        names = archive.namelist()
        assert all(n.startswith(f"{run.name}/") and ".." not in n for n in names), names
        assert not any("IR_9999" in n or "elsewhere" in n for n in names)
        assert all(b"the users file" not in archive.read(n) for n in names)

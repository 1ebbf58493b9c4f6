"""Each bad input is refused with a message naming the file (and line), exit 2, and no folder left."""

from __future__ import annotations

import json
import re
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from rig_testdata.legacy_export import export_run

from .conftest import import_args


@pytest.fixture(scope="module")
def legacy_files(sim_runs: dict, tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("legacy")
    files = export_run(sim_runs["dual-steel"], out / "jpeg", {"thermocouples": -3.0, "camera": 7.0})
    files["tools"] = export_run(sim_runs["dual-steel"], out / "tools", {}, camera="tools-csv")["camera"]
    files["tdms"] = export_run(sim_runs["dual-steel"], out / "tdms", {}, thermocouples="tdms")["thermocouples"]
    return files


def _copy(files: dict, tmp: Path) -> dict:
    copied = {}
    for key in ("plc", "thermocouples", "camera", "tools", "tdms"):
        target = tmp / "in" / key / Path(files[key]).name
        target.parent.mkdir(parents=True, exist_ok=True)
        (shutil.copytree if Path(files[key]).is_dir() else shutil.copy2)(files[key], target)
        copied[key] = target
    return copied


def _cut_text(path: Path, keep: float) -> None:
    text = path.read_text()
    path.write_text(text[:int(len(text) * keep)])


def _replace_in_header(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    path.write_text(text.replace(old, new, 1))


def _swap_rows(path: Path, first: int) -> None:
    lines = path.read_text().splitlines(keepends=True)
    lines[first], lines[first + 1] = lines[first + 1], lines[first]
    path.write_text("".join(lines))


def _shift_lvm_dates(path: Path) -> None:   # the thermocouple log of another day
    text = path.read_text()
    date = next(line.split("\t")[1] for line in text.splitlines() if line.startswith("Date"))
    path.write_text(text.replace(date, "2001/01/01"))


CASES: dict[str, tuple[Callable[[dict], None], str, list[str]]] = {
    "truncated LVM": (lambda f: _cut_text(f["thermocouples"], 0.5), "thermocouples.lvm",
                      ["truncated", "line"]),
    "foreign file as LVM": (lambda f: shutil.copy2(f["plc"], f["thermocouples"]), "thermocouples.lvm",
                            ["not an LVM file"]),
    "misnamed LVM channel": (lambda f: _replace_in_header(f["thermocouples"], "\tTemperature_1", "\tTemp_1"),
                             "thermocouples.lvm", ["no channel 'Temperature_1'", "Temp_1"]),
    "truncated TDMS": (lambda f: (f["tdms"].write_bytes(f["tdms"].read_bytes()[:-5000]),
                                  f.__setitem__("thermocouples", f["tdms"])), "thermocouples.tdms", ["truncated"]),
    "missing PLC column": (lambda f: _replace_in_header(f["plc"], "Power", "Pwr"), "plc_gui.csv",
                           ["no column 'Power'", "line 1"]),
    "PLC time backwards": (lambda f: _swap_rows(f["plc"], 500), "plc_gui.csv", ["time runs backwards", "line 502"]),
    "truncated PLC log": (lambda f: _cut_text(f["plc"], 0.5), "plc_gui.csv", ["truncated"]),
    "PLC log of a foreign file": (lambda f: shutil.copy2(sorted(f["camera"].iterdir())[3], f["plc"]),
                                  "plc_gui.csv", ["cannot be read as text"]),
    "sources do not overlap": (lambda f: _shift_lvm_dates(f["thermocouples"]),
                               "thermocouples.lvm", ["do not overlap", "--offset"]),
    "truncated JPEG": (lambda f: (lambda p: p.write_bytes(p.read_bytes()[:3000]))(sorted(f["camera"].iterdir())[7]),
                       "IR_00008.jpg", ["truncated"]),
    "truncated FLIR Tools CSV": (lambda f: (_cut_text(sorted(f["tools"].iterdir())[4], 0.6),
                                            f.__setitem__("camera", f["tools"])),
                                 "IR_00005.csv", ["line", "truncated"]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_refused_and_nothing_written(legacy_files: dict, sim_map: Path, tmp_path: Path, cli, case: str) -> None:
    spoil, culprit, words = CASES[case]
    files = _copy(legacy_files, tmp_path)
    spoil(files)
    out = tmp_path / "runs"
    out.mkdir()
    done = cli(*import_args(files, "dual-steel", sim_map, out))
    assert done.returncode == 2, (done.stdout, done.stderr)
    message = done.stderr.strip().splitlines()[-1]
    assert culprit in message, message
    for word in words:
        assert word.lower() in message.lower(), message
    assert list(out.iterdir()) == [], "a refused import left files behind"


def test_bad_arguments_and_a_second_import(legacy_files: dict, sim_map: Path, tmp_path: Path, cli) -> None:
    out = tmp_path / "runs"
    for extra, word in ((["--offset", "plc=3"], "reference clock"), (["--offset", "camera=soon"], "not a number"),
                        (["--wheel", "dual-cfrp"], "invalid choice: 'dual-cfrp'")):
        done = cli(*import_args(legacy_files, "dual-steel", sim_map, out, *extra))
        assert done.returncode == 2 and word in done.stderr, done.stderr
    done = cli(*import_args(legacy_files, "dual-steel", sim_map, out))
    assert done.returncode == 0, done.stderr
    assert "warning: camera: its clock" not in done.stdout   # 7 s is no cause for a warning
    first = sorted(p.name for p in out.iterdir())
    again = cli(*import_args(legacy_files, "dual-steel", sim_map, out))
    assert again.returncode == 2 and "imported before" in again.stderr
    assert sorted(p.name for p in out.iterdir()) == first


def test_a_clock_far_off_is_warned_and_can_be_given(legacy_files: dict, sim_runs: dict, sim_map: Path, cli,
                                                    tmp_path: Path) -> None:
    files = export_run(sim_runs["dual-steel"], tmp_path / "legacy", {"thermocouples": 95.0, "camera": -40.0})
    done = cli(*import_args(files, "dual-steel", sim_map, tmp_path / "found"))
    assert done.returncode == 0, done.stderr
    truth = files["true_offsets"]   # 95 s and −40 s less the PLC PC's part second
    for kind in ("thermocouples", "camera"):
        found = re.search(rf"warning: {kind}: its clock was ([-+][\d.]+) s off the PLC's", done.stdout)
        assert found and float(found.group(1)) == pytest.approx(truth[kind], abs=1.0), done.stdout
    given = cli(*import_args(files, "dual-steel", sim_map, tmp_path / "given", "--offset", "camera=-20"))
    assert given.returncode == 0, given.stderr
    found = re.search(r"warning: camera: --offset -20.0 s, the data suggest ([-+][\d.]+) s", given.stdout)
    assert found and float(found.group(1)) == pytest.approx(truth["camera"], abs=1.0), given.stdout
    meta = json.loads((next((tmp_path / "given").iterdir()) / "run.json").read_text())
    assert meta["imported"]["offsets"]["camera"]["used_s"] == -20.0


def test_a_disk_that_fills_while_writing_leaves_nothing(legacy_files: dict, sim_map: Path, small_disk, cli) -> None:  # noqa: F811
    """The import is checked, then written under a hidden name: a disk too small for the run folder
    (a 2 MB tmpfs; the thermocouples alone are larger) ends in exit 1 and no folder, half or whole."""
    out = small_disk(2)
    done = cli(*import_args(legacy_files, "dual-steel", sim_map, out))
    assert done.returncode == 1, (done.stdout, done.stderr)
    assert "No space left on device" in done.stderr
    assert list(out.iterdir()) == []

"""One permission policy for a run folder: every file gets what the process's umask gives a new
file (0644 from a shell, 0640 under the systemd unit's UMask=0027 for the rig-daq group) — the
camera images too, which were 0600 while the CSVs were 0644."""

import os
import stat

import pytest

from rig_daq.protocol import AlpineTest, TestRequest
from rig_daq.rig.simulated import simulated_rig
from rig_daq.runfolder import RunFolder
from rig_daq.schema import RunMeta


@pytest.fixture(params=[0o022, 0o027])
def umask(request):
    before = os.umask(request.param)
    yield request.param
    os.umask(before)


def test_every_file_of_a_run_folder_has_the_folders_permissions(tmp_path, umask):
    with simulated_rig(wheel="dual-steel") as io:
        export = io.camera.directory
        meta = AlpineTest(io, TestRequest("dual-steel", 2500, 0.01, 0.02), tmp_path).run()
        run = tmp_path / meta["id"]
        assert stat.S_IMODE(next(export.glob("IR_*.jpg")).stat().st_mode) == 0o666 & ~umask
    modes = {p.relative_to(run).as_posix(): stat.S_IMODE(p.stat().st_mode) for p in run.rglob("*") if p.is_file()}
    images = [name for name in modes if name.startswith("camera/")]
    assert images and "run.json" in modes and "plc.parquet" in modes
    assert {name: mode for name, mode in modes.items() if mode != 0o666 & ~umask} == {}


def test_an_export_with_other_permissions_is_copied_not_linked(tmp_path, umask):
    """FLIR Tools' files may carry any mode: the run's copy gets the folder's, the export keeps its own."""
    source = tmp_path / "IR_00001.jpg"
    source.write_bytes(b"\xff\xd8 a FLIR export \xff\xd9")
    os.chmod(source, 0o600)
    folder = RunFolder.create(tmp_path / "runs", RunMeta(id="r1", wheel="dual-steel"))
    assert folder.ingest_image(source) == "camera/IR_00001.jpg"
    kept = folder.path / "camera" / "IR_00001.jpg"
    assert stat.S_IMODE(kept.stat().st_mode) == 0o666 & ~umask and kept.read_bytes() == source.read_bytes()
    assert stat.S_IMODE(source.stat().st_mode) == 0o600 and source.stat().st_nlink == 1
    folder.finish("aborted", "a test of ingest_image")

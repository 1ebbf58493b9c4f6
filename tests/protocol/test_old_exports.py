"""The camera's folder holds the last test's exports (FLIR Tools never clears it): only exports
taken after the test began are its own — by the image's EXIF capture time, or for a file without
one its modification time — and the rest stay where they are, named in one event."""

import os
import time
from datetime import datetime, timedelta

import numpy as np
import pandas as pd

from plc_sim.flir_export import write_flir_jpeg
from rig_daq.protocol import AlpineTest, TestRequest
from rig_daq.rig.simulated import simulated_rig
from rig_testdata.legacy_export import exif_segment


def old_export(path, taken: datetime | None, mtime: float):
    """A radiometric JPEG of a warm tyre, with EXIF DateTimeOriginal ``taken`` (None: no EXIF)."""
    write_flir_jpeg(path, np.full((120, 160), 60.0))
    if taken is not None:
        data = path.read_bytes()
        path.write_bytes(data[:2] + exif_segment(taken) + data[2:])
    os.utime(path, (mtime, mtime))


def test_exports_from_before_the_test_are_left_where_they_are(tmp_path):
    yesterday = datetime.now() - timedelta(days=1)
    with simulated_rig(wheel="dual-steel") as io:
        folder = io.camera.directory
        old = {"IR_old_1.jpg": (yesterday, yesterday.timestamp()),
               "IR_old_2.jpg": (yesterday, time.time()),            # copied back today: its EXIF says when
               "IR_old_3.jpg": (None, yesterday.timestamp())}       # no EXIF: its modification time
        for name, (taken, mtime) in old.items():
            old_export(folder / name, taken, mtime)
        meta = AlpineTest(io, TestRequest("dual-steel", 2500, 0.05, 0.05), tmp_path).run()
        assert all((folder / name).exists() for name in old)     # left there
    run = tmp_path / meta["id"]
    thermal = pd.read_csv(run / "thermal.csv")
    assert meta["outcome"] == "completed" and len(thermal) > 10
    assert not thermal["file"].str.contains("old").any()
    assert not any("old" in p.name for p in (run / "camera").iterdir())
    events = pd.read_csv(run / "events.csv")["message"]
    [told] = [m for m in events if "taken before this test" in m]
    assert told.startswith(f"camera: 3 exports in {folder}") and "IR_old_1.jpg" in told and "IR_old_3.jpg" in told

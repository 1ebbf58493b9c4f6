"""The data disk, for real: a small tmpfs (tests/conftest.py: needs root, as CI has). Too little
room refuses the start; a disk that fills mid-run stops the test safely with that reason, the
space held back takes the final records, and what was written stays readable."""

import errno
import json
import os
import re

import pandas as pd
import pytest

from rig_daq.protocol import AlpineTest, TestRequest
from rig_daq.rig.simulated import simulated_rig
from rig_daq.runfolder import COLUMNS


def fill(folder, leave_bytes=0):
    """Another writer fills the disk, leaving ``leave_bytes`` free (0: until it is full)."""
    chunk = bytes(64 * 1024)
    with open(folder / "ballast.bin", "wb", buffering=0) as handle:
        while True:
            stat = os.statvfs(folder)
            room = stat.f_bavail * stat.f_frsize - leave_bytes
            if leave_bytes and room <= 0:
                return
            try:
                handle.write(chunk[:max(4096, min(len(chunk), room))] if leave_bytes else chunk)
            except OSError as exc:
                assert exc.errno == errno.ENOSPC
                return


def run_on(disk, free_roll_h=0.1, braking_h=0.2, at_braking_s=None, leave_bytes=0):
    def hook(test):
        if test.phase.value == "braking" and test.t - test.phase_started >= at_braking_s and not hook.done:
            hook.done = True
            fill(disk, leave_bytes)
    hook.done = False
    with simulated_rig(wheel="dual-steel") as io:
        test = AlpineTest(io, TestRequest("dual-steel", 2500, free_roll_h, braking_h), disk,
                          hooks=[hook] if at_braking_s is not None else [])
        meta = test.run()
        plant = io.simulator.plant
        assert plant.pressure_bar < 0.1 and plant.speed_kmh < 0.5 and plant.axle_force_n < 500
    return meta, disk / meta["id"]


def assert_readable(folder):
    """Every CSV parses with whole rows only, and run.json says how the run ended."""
    for name, columns in COLUMNS.items():
        lines = (folder / name).read_text().splitlines()
        assert lines[0] == ",".join(columns)
        frame = pd.read_csv(folder / name)
        assert list(frame.columns) == list(columns) and frame["t_s"].notna().all()
        assert frame["t_s"].is_monotonic_increasing
    meta = json.loads((folder / "run.json").read_text())
    assert meta["outcome"] == "aborted" and meta["ended_utc"] is not None
    assert not (folder / "run.reserve").exists() and not (folder / "run.lock").exists()
    return meta


def test_too_little_room_refuses_the_start(small_disk):
    disk = small_disk(1.0)
    meta, folder = run_on(disk)
    assert meta["outcome"] == "aborted"
    assert re.match(rf"check failed: the data disk at {disk} has [01]\.\d MB free; this test writes about \d\.\d MB",
                    meta["abort_reason"]), meta["abort_reason"]
    events = pd.read_csv(folder / "events.csv")["message"].tolist()
    assert "loading" not in events


def test_disk_filling_mid_run_stops_the_test_with_the_final_records_on_disk(small_disk):
    disk = small_disk(8.0)
    meta, folder = run_on(disk, at_braking_s=30, leave_bytes=100_000)
    assert meta["abort_reason"].startswith("data disk free space 0.") and "the final records need" in \
        meta["abort_reason"], meta["abort_reason"]
    assert assert_readable(folder) == meta
    events = pd.read_csv(folder / "events.csv")["message"].tolist()
    assert events[-4:] == ["safe stop: brake released", "safe stop: wheel stopped", "safe stop: axle unloaded",
                           "aborted"]
    tcs = pd.read_csv(folder / "thermocouples.csv")
    assert tcs["t_s"].iloc[-1] >= meta["abort_t_s"] and tcs["t_s"].diff().max() < 0.11   # nothing lost


def test_a_full_disk_stops_the_test_and_keeps_every_whole_row(small_disk):
    disk = small_disk(8.0)
    meta, folder = run_on(disk, at_braking_s=30, leave_bytes=0)
    assert meta["abort_reason"].startswith("data disk free space 0.0 MB below"), meta["abort_reason"]
    assert assert_readable(folder) == meta
    events = pd.read_csv(folder / "events.csv")["message"].tolist()
    assert events[-4:] == ["safe stop: brake released", "safe stop: wheel stopped", "safe stop: axle unloaded",
                           "aborted"]


def test_a_write_that_fails_stops_the_test_and_the_reserve_takes_the_final_records(small_disk):
    """Out of inodes: free bytes galore, so the free-space monitor stays quiet, but the next camera
    image cannot be created; the write error itself stops the test."""
    disk = small_disk(8.0, inodes=400)

    def exhaust(test):
        if test.phase.value == "braking" and test.t - test.phase_started >= 30 and not exhaust.at:
            exhaust.at = test.t
            for n in range(10_000):
                try:
                    (disk / f"empty-{n}").touch()
                except OSError as exc:
                    assert exc.errno == errno.ENOSPC
                    return
    exhaust.at = None
    with simulated_rig(wheel="dual-steel") as io:
        meta = AlpineTest(io, TestRequest("dual-steel", 2500, 0.1, 0.2), disk, hooks=[exhaust]).run()
        plant = io.simulator.plant
        assert plant.pressure_bar < 0.1 and plant.speed_kmh < 0.5 and plant.axle_force_n < 500
    folder = disk / meta["id"]
    assert meta["abort_reason"] == f"data disk: cannot write to {folder}: No space left on device", meta["abort_reason"]
    assert 0 < meta["abort_t_s"] - exhaust.at <= 31                        # the next image could not be kept
    assert assert_readable(folder) == meta
    events = pd.read_csv(folder / "events.csv")["message"].tolist()
    assert events[-4:] == ["safe stop: brake released", "safe stop: wheel stopped", "safe stop: axle unloaded",
                           "aborted"]


def test_a_row_log_on_a_full_disk_keeps_whole_rows_and_catches_up(small_disk):
    from rig_daq.runfolder import CsvLog, DiskError

    disk = small_disk(1.0)
    log = CsvLog(disk / "thermocouples.csv", COLUMNS["thermocouples.csv"])
    row = {c: 1.5 for c in COLUMNS["thermocouples.csv"][2:]}
    for k in range(10):
        log.write_row(k * 0.1, "2026-01-01T00:00:00.000Z", row)
    log.flush(sync=True)
    size = (disk / "thermocouples.csv").stat().st_size
    fill(disk)                                                         # someone else fills the disk
    for k in range(10, 3000):                                          # more than a page's worth of rows
        log.write_row(k * 0.1, "2026-01-01T00:00:00.000Z", row)
    with pytest.raises(DiskError, match="cannot write thermocouples.csv: No space left on device"):
        log.flush(sync=False)
    assert (disk / "thermocouples.csv").stat().st_size == size          # cut back to the whole rows
    (disk / "ballast.bin").unlink()                                    # room again
    log.close()
    frame = pd.read_csv(disk / "thermocouples.csv")
    assert len(frame) == 3000 and frame["t_s"].diff().round(3).eq(0.1).iloc[1:].all()   # nothing lost


def test_the_start_counts_everything_the_test_writes(tmp_path):
    """events.csv's estimate covers the whole folder, camera images included (they were left out:
    "about 27.0 MB" for a folder of 65 MB)."""
    meta, folder = run_on(tmp_path, free_roll_h=0.1, braking_h=0.1)
    assert meta["outcome"] == "completed"
    events = pd.read_csv(folder / "events.csv")["message"]
    [said] = [m for m in events if m.startswith("data disk:")]
    estimate_mb = float(re.search(r"the test writes about ([\d.]+) MB", said).group(1))
    written = sum(f.stat().st_size for f in folder.rglob("*") if f.is_file())
    images = sum(f.stat().st_size for f in (folder / "camera").iterdir())
    assert images > 0.3 * written                                        # the images are much of it
    assert written / 1e6 <= estimate_mb <= 2.0 * written / 1e6, (estimate_mb, written / 1e6)


def test_a_disk_that_will_not_hold_the_rest_of_the_test_is_said_before_it_stops_it(small_disk, tmp_path):
    """Another writer leaves room for a minute or two more: a warning (events.csv, the status, word to
    the technician) comes first, with the time the disk has left, then the disk monitor's stop."""
    import tomllib

    from rig_daq.config import parse_config
    from rig_daq.notify import RunWarnings, outbox_of

    disk = small_disk(8.0)
    config = parse_config(tomllib.loads('[notify]\nwebhooks = ["http://127.0.0.1:9/hook"]\n'))
    warn, statuses = RunWarnings(disk, config), []

    def hook(test):
        if test.phase.value == "braking" and test.t - test.phase_started >= 30 and not hook.done:
            hook.done = True
            fill(disk, int(test.disk_watch.reserve_bytes) + 600_000)

    def progress(status):
        statuses.append(status)
        warn(status, lambda: test.folder.meta)

    hook.done = False
    with simulated_rig(wheel="dual-steel") as io:
        test = AlpineTest(io, TestRequest("dual-steel", 2500, 0.1, 0.2), disk, hooks=[hook], progress=progress)
        meta = test.run()
    folder = disk / meta["id"]
    assert meta["abort_reason"].startswith("data disk free space"), meta["abort_reason"]
    events = pd.read_csv(folder / "events.csv")
    [low] = events[events["message"].str.startswith("data disk low")].itertuples()
    assert low.kind == "warning" and low.t_s < meta["abort_t_s"]
    said = re.search(r"([\d.]+) MB free at .*it fills in about (\d+) min", low.message)
    lasted_min = (meta["abort_t_s"] - low.t_s) / 60
    assert float(said.group(1)) < 8 and abs(int(said.group(2)) - lasted_min) <= max(1.0, 0.5 * lasted_min), \
        (low.message, lasted_min)
    flagged = [s["disk_low"] for s in statuses if s.get("disk_low")]
    assert flagged and flagged[0]["t_s"] == pytest.approx(low.t_s, abs=0.01)
    [word] = [m for m in outbox_of(disk, config).messages() if m.event == "disk low"]
    assert word.fields["run_id"] == meta["id"] and word.fields["free_mb"] == flagged[0]["free_mb"]
    assert "the data disk is low" in word.text and len(outbox_of(disk, config).messages()) == 1   # once a run

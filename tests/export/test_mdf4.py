"""MDF4 read back by asammdf: a folder written by hand against values worked out here, and a real
simulated run against its own CSVs, value by value at each time, with units, descriptions, the
header and the attachments."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from asammdf import MDF

from rig_daq.record import read_csv
from rig_daq.schema import FILES

from .conftest import rig_daq, same_values

NOT_CHANNELS = ("t_s", "utc")

HAND_META = {"id": "hand-1", "schema_version": 2, "source": "rig", "rig": "lab-b", "operator": "A. Okafor",
             "wheel": "dual-steel", "setpoints": {"braking_power_w": 2500.0}, "outcome": "aborted",
             "abort_reason": "brake limit 300 °C reached", "started_utc": "2026-12-01T07:30:00.000Z",
             "ended_utc": "2026-12-01T08:00:00.000Z"}


def _hand_folder(tmp_path: Path) -> Path:
    """A run folder written line by line: every stream a few rows, every dtype, an empty cell."""
    folder = tmp_path / "hand-1"
    folder.mkdir()
    plc = FILES["plc.csv"]
    row = {c.name: {"float64": "1.5000", "int64": "3", "bool": "1", "string": "braking"}[c.dtype] for c in plc.columns}
    lines = [",".join(plc.names)]
    for t in (0.0, 1.0, 2.0):
        cells = {**row, "t_s": f"{t:.4f}", "utc": f"2026-12-01T07:30:0{int(t)}.000Z",
                 "braking_power_w": "" if t == 0 else f"{2500 + t:.4f}", "speed_kmh": f"{20 - t:.4f}"}
        lines.append(",".join(cells[n] for n in plc.names))
    (folder / "plc.csv").write_text("\n".join(lines) + "\n")
    (folder / "thermocouples.csv").write_text(
        "t_s,utc,shoe_c,beam_c,shoe_status,beam_status,cold_junction_c\n"
        "0.0000,2026-12-01T07:30:00.000Z,20.5000,19.2500,ok,ok,22.0000\n"
        "0.1000,2026-12-01T07:30:00.100Z,21.0000,,ok,open,22.0000\n")
    (folder / "thermal.csv").write_text("t_s,utc,file,tyre_avg_c,tyre_max_c,rim_c\n"
                                        "30.0000,2026-12-01T07:30:30.000Z,camera/IR_1.jpg,41.2500,55.5000,38.1250\n")
    (folder / "loadcell.csv").write_text("t_s,utc,axle_force_n,ok\n0.0000,2026-12-01T07:30:00.000Z,20010.5000,1\n"
                                         "1.0000,2026-12-01T07:30:01.000Z,,0\n")
    (folder / "events.csv").write_text('t_s,utc,kind,message\n0.0000,2026-12-01T07:30:00.000Z,phase,checks\n'
                                       '2.0000,2026-12-01T07:30:02.000Z,limit,"abort: brake 301 °C, past 300"\n')
    (folder / "run.json").write_text(json.dumps(HAND_META))
    return folder


def test_a_hand_written_folder_reads_back_as_written(tmp_path):
    folder = _hand_folder(tmp_path)
    done = rig_daq("export", folder, "--format", "mdf4", "--out", tmp_path / "hand.mf4")
    assert done.returncode == 0, done.stderr
    with MDF(tmp_path / "hand.mf4") as mdf:
        assert mdf.version == "4.10"
        groups = {g.channel_group.acq_name: i for i, g in enumerate(mdf.groups)}
        assert set(groups) == {"plc", "thermocouples", "thermal", "loadcell", "events"}
        shoe = mdf.get("shoe_c", group=groups["thermocouples"])
        assert shoe.samples.tolist() == [20.5, 21.0] and shoe.timestamps.tolist() == [0.0, 0.1]
        assert shoe.unit == "°C" and "shoe thermocouple temperature" in shoe.comment
        beam = mdf.get("beam_c", group=groups["thermocouples"]).samples
        assert beam[0] == 19.25 and math.isnan(beam[1])                          # the empty cell: NaN
        assert mdf.get("beam_status", group=groups["thermocouples"]).samples.tolist() == [b"ok", b"open"]
        power = mdf.get("braking_power_w", group=groups["plc"])
        assert math.isnan(power.samples[0]) and power.samples[1:].tolist() == [2501.0, 2502.0]
        assert mdf.get("speed_kmh", group=groups["plc"]).samples.tolist() == [20.0, 19.0, 18.0]
        assert mdf.get("phase", group=groups["plc"]).samples.tolist() == [b"braking"] * 3
        tyre = mdf.get("tyre_avg_c", group=groups["thermal"])
        assert tyre.samples.tolist() == [41.25] and tyre.timestamps.tolist() == [30.0] and "(L1)" in tyre.comment
        assert "(A1)" in mdf.get("tyre_max_c").comment and "(A2)" in mdf.get("rim_c").comment
        assert mdf.get("rim_c").samples.tolist() == [38.125]
        assert mdf.get("ok", group=groups["loadcell"]).samples.tolist() == [1, 0]
        assert mdf.get("message", group=groups["events"]).samples[1].decode() == "abort: brake 301 °C, past 300"
        assert (mdf.header.author, mdf.header.project) == ("A. Okafor", "lab-b")
        assert mdf.header.subject == "dual-steel at 2500 W"
        assert mdf.header.start_time.isoformat() == "2026-12-01T07:30:00+00:00"
        attached = {Path(mdf.extract_attachment(i)[1]).name: bytes(mdf.extract_attachment(i)[0])
                    for i in range(len(mdf.attachments))}
    assert attached == {name: (folder / name).read_bytes() for name in ("run.json", "events.csv")}
    assert b"##DZ" in (tmp_path / "hand.mf4").read_bytes()                       # compressed data blocks


@pytest.mark.parametrize("which", ["completed", "aborted"])
def test_a_simulated_run_reads_back_equal_to_its_csvs(which, request, tmp_path, cli):
    folder = request.getfixturevalue(which)
    out = tmp_path / "run.mf4"
    code, _, err = cli("export", folder, "--format", "mdf4", "--out", out)
    assert code == 0, err
    meta = json.loads((folder / "run.json").read_text())
    checked = 0
    with MDF(out) as mdf:
        groups = {g.channel_group.acq_name: i for i, g in enumerate(mdf.groups)}
        for name, described in FILES.items():
            frame = read_csv(folder, name).sort_values("t_s", kind="stable")
            if not len(frame):
                assert name.removesuffix(".csv") not in groups
                continue
            group = groups[name.removesuffix(".csv")]
            for column in described.columns:
                if column.name in NOT_CHANNELS:
                    continue
                signal = mdf.get(column.name, group=group, raw=False)
                assert np.array_equal(signal.timestamps, frame["t_s"].to_numpy(dtype=float)), (name, column.name)
                assert same_values(frame[column.name], signal.samples, column.dtype), (name, column.name)
                assert signal.unit == column.unit and column.description in signal.comment
                checked += len(frame)
        author = meta["operator"] or (meta.get("started_by") or {}).get("name", "")
        assert mdf.header.author == author and mdf.header.project == meta["rig"]
        assert meta["wheel"] in mdf.header.subject
        assert bytes(mdf.extract_attachment(0)[0]) == (folder / "run.json").read_bytes()
    assert checked > 10_000    # the thermocouples' 10 Hz rows among them

"""Nothing half-published is ever visible: the catalog is read in a loop while three processes
publish runs of three rigs and an import of the old rig's files publishes too, and every run it
shows has every stream whole (each stream's rows equal the count its run row was written with)."""

import subprocess
import sys
import time

from drivers.config import CameraConfig
from plc_sim.harness import SERVICE_SIM_DEFAULTS
from plc_sim.rig import scaled_camera
from rig_daq.store.catalog import Catalog
from rig_testdata.legacy_export import export_run
from tests.conftest import sim_run

from .conftest import ROOT, synthetic

STREAMS = ("plc", "thermocouples", "loadcell", "thermal", "events")
WHOLE = ("SELECT r.rig, r.run_id, " + ", ".join(f"r.rows_{s} = coalesce({s}.n, 0) AS {s}_whole" for s in STREAMS)
         + " FROM runs r " + " ".join(f"LEFT JOIN (SELECT rig, run_id, count(*) AS n FROM {s} GROUP BY ALL) {s} "
                                      "USING (rig, run_id)" for s in STREAMS))


def test_readers_never_see_a_run_with_streams_missing(tmp_path, store):
    dirs = {rig: tmp_path / rig for rig in ("P1", "P2", "P3")}
    expected = {(rig, f.name) for rig, d in dirs.items() for f in synthetic(d, 6, rig)}
    old = sim_run(tmp_path / "old-data", "old", wheel="dual-steel", power=2500, braking_h=0.1)
    files = export_run(old, tmp_path / "legacy", {"thermocouples": -3.0, "camera": 7.0})
    cam = scaled_camera(CameraConfig(), *SERVICE_SIM_DEFAULTS["camera_size"])
    geometry = tmp_path / "legacy.toml"
    geometry.write_text(f"[camera]\nline_l1 = {[list(p) for p in cam.line_l1]}\nregion_a1 = {list(cam.region_a1)}\n"
                        f"region_a2 = {list(cam.region_a2)}\n")
    cli = [sys.executable, "-m", "rig_daq"]
    jobs = [subprocess.Popen([*cli, "store", "sync", str(d), "--store", str(store)], cwd=ROOT,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE) for d in dirs.values()]
    jobs.append(subprocess.Popen([*cli, "import", "--wheel", "dual-steel", "--braking-power", "2500", "--plc",
                                  str(files["plc"]), "--thermocouples", str(files["thermocouples"]), "--camera",
                                  str(files["camera"]), "--map", str(geometry), "--ambient", "25", "--out",
                                  str(tmp_path / "imported"), "--rig", "old-rig", "--store", str(store)],
                                 cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE))
    seen, reads = set(), 0
    deadline = time.monotonic() + 300
    while any(job.poll() is None for job in jobs):
        assert time.monotonic() < deadline, "the publishers did not finish"
        with Catalog([store]) as catalog:
            for rig, run_id, *whole in catalog.query(WHOLE).rows:
                streams = dict(zip(STREAMS, whole, strict=True))
                assert all(whole), f"{rig}/{run_id} visible with a stream not whole: {streams}"
                seen.add((rig, run_id))
        reads += 1
    for job in jobs:
        out, err = job.communicate()
        assert job.returncode == 0, err.decode()
    with Catalog([store]) as catalog:
        final = catalog.query(WHOLE).rows
    assert all(all(row[2:]) for row in final)
    runs = {(r[0], r[1]) for r in final}
    assert expected <= runs and sum(1 for rig, _ in runs if rig == "old-rig") == 1 and len(runs) == 19
    assert reads >= 3 and seen <= runs   # it read while they published, and saw only runs that are there
    assert not [p for p in store.rglob(".*") if p.is_dir()]   # no hidden copy left behind

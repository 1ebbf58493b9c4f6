"""A run's id is stamped to the second: a test that ends within the second it started (refused by its
start-up checks, aborted at once) and the next one started then would meet in one folder. The next
gets ``-2``; the folder that was there is left as it was."""

from datetime import UTC, datetime, timedelta

from rig_daq.protocol import AlpineTest, TestRequest
from rig_daq.rig.simulated import simulated_rig


def test_a_test_started_in_the_second_of_another_gets_a_folder_of_its_own(tmp_path):
    with simulated_rig(wheel="dual-steel") as io:
        rig, now = io.config.rig.resolved, datetime.now(UTC)
        taken = [f"{t:%Y%m%dT%H%M%SZ}-{rig}-dual-steel-2500W" for t in (now, now + timedelta(seconds=1))]
        for name in taken:   # this second's and the next: the test starts in one of them
            (tmp_path / name).mkdir()
            (tmp_path / name / "run.json").write_text("another test's")
        meta = AlpineTest(io, TestRequest("dual-steel", 2500, 0.01, 0.01), tmp_path).run()
    assert meta["id"] in {f"{name}-2" for name in taken} and meta["outcome"] == "completed"
    for name in taken:
        assert [p.name for p in (tmp_path / name).iterdir()] == ["run.json"]
        assert (tmp_path / name / "run.json").read_text() == "another test's"

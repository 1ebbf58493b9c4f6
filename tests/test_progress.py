"""`rig-daq run`'s progress: a bar over the whole protocol with the wall-clock ETA on a terminal
(a real pseudo-terminal here), plain lines in a log."""

import os
import pty
import re
import subprocess
import sys

SHORT = ["--free-roll-h", "0.05", "--braking-h", "0.05"]


def test_a_terminal_gets_a_bar_with_the_eta(tmp_path):
    leader, follower = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "rig_daq", "run", "--sim", "--wheel", "dual-steel", "--power",
                             "2500", "--out", str(tmp_path), *SHORT], stdout=subprocess.PIPE, stderr=follower,
                            env={**os.environ, "COLUMNS": "200", "TERM": "xterm"})
    os.close(follower)
    chunks = []
    while True:
        try:
            data = os.read(leader, 65536)
        except OSError:           # the other end closed: the run is over
            break
        if not data:
            break
        chunks.append(data)
    proc.wait(timeout=120)
    os.close(leader)
    screen = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", b"".join(chunks).decode(errors="replace"))
    assert proc.returncode == 0
    assert "━" in screen and "ETA" in screen and re.search(r"\d+%", screen)     # rich's bar, share, ETA
    assert re.search(r"\d\.\d\d h done, \d\.\d\d h left", screen)
    assert "braking" in screen and "model: no limit before the end of braking" in screen


def test_a_log_gets_plain_lines(tmp_path):
    out = subprocess.run([sys.executable, "-m", "rig_daq", "run", "--sim", "--wheel", "dual-steel", "--power", "2500",
                          "--out", str(tmp_path), *SHORT], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and "\x1b[" not in out.stderr
    lines = [line for line in out.stderr.splitlines() if "h left" in line]
    assert [line.split()[0] for line in lines] == ["checks", "loading", "spin-up", "free-roll", "braking", "stopping"]
    assert int(lines[-1].split()[1]) >= 95                                      # stopping: at the end


def test_a_plc_outage_is_one_line_and_the_libraries_talk_to_run_log(tmp_path):
    """python-snap7's reconnection warnings went to the terminal between the progress lines; the
    braking line read "braking 4 W" before the power was held."""
    out = subprocess.run([sys.executable, "-m", "rig_daq", "run", "--sim", "--wheel", "dual-steel", "--power", "2500",
                          "--out", str(tmp_path), *SHORT, "--fault", "plc-drop@braking+1m"],
                         capture_output=True, text=True, timeout=180)
    assert out.returncode == 3, out.stderr[-2000:]
    assert "Reconnection attempt" not in out.stderr and "snap7" not in out.stderr
    [folder] = [p for p in tmp_path.iterdir() if p.is_dir()]
    assert "Reconnection attempt" in (folder / "run.log").read_text()
    lost = [line for line in out.stderr.splitlines() if "PLC link lost" in line]
    assert len(lost) == 1 and re.match(r"\d+:\d\d:\d\d  gap: PLC link lost", lost[0]), out.stderr[-3000:]
    braking = next(line for line in out.stderr.splitlines() if line.split()[:1] == ["braking"])
    assert "braking ramping to 2500 W" in braking, braking
    summary = out.stdout
    assert re.search(r"free-roll power\s+\d+\.\d W", summary) and "  W" not in summary, summary


def test_an_unknown_value_reads_as_a_dash_without_its_unit():
    from rig_daq.cli.output import quantity
    from rig_daq.cli.progress import readings
    assert quantity(None, unit="W") == "—" and quantity(1514.63, unit="W") == "1514.6 W"
    assert "speed — " in readings({"speed_kmh": None}) and "— km/h" not in readings({})

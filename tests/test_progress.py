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

"""deploy/: the systemd unit is checked by systemd itself (`systemd-analyze verify`), its
hardening is there, and the example configs load."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

from rig_daq.config import load_config
from tests.conftest import ci_installed, unavailable

ROOT = Path(__file__).resolve().parents[1]
UNIT = ROOT / "deploy" / "linux" / "rig-daq.service"


def systemd_analyze():
    ci_installed()
    tool = shutil.which("systemd-analyze")
    if tool is None:
        unavailable("systemd-analyze is not installed (Debian package systemd)")
    return tool


def test_the_unit_verifies(tmp_path):
    tool = systemd_analyze()
    text = UNIT.read_text()
    exec_start = re.search(r"^ExecStart=(\S+)", text, flags=re.M).group(1)
    assert exec_start == "/opt/rig-daq/.venv/bin/rig-daq"
    # verify needs the program to exist: point it at this checkout's entry point, the rest unchanged
    here = Path(sys.executable).with_name("rig-daq")
    unit = tmp_path / "rig-daq.service"
    unit.write_text(text.replace(exec_start, str(here)))
    done = subprocess.run([tool, "verify", str(unit)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and done.stderr.strip() == "", done.stderr
    security = subprocess.run([tool, "security", "--offline=yes", str(unit)], capture_output=True, text=True,
                              timeout=60)
    exposure = float(re.search(r"Overall exposure level for \S+: ([\d.]+)", security.stdout).group(1))
    print(f"systemd-analyze security: exposure {exposure} (0 safest … 10)")
    assert exposure < 4.0


def test_the_unit_runs_as_its_own_user_with_the_token_from_a_file_and_a_read_only_system():
    settings = dict(re.findall(r"^(\w+)=(.*)$", UNIT.read_text(), flags=re.M))
    assert settings["User"] == "rig-daq" and settings["EnvironmentFile"] == "/etc/rig-daq/token.env"
    assert settings["ExecStart"].endswith("serve --config /etc/rig-daq/rig.toml")
    assert settings["Restart"] == "on-failure" and settings["StandardOutput"] == "journal"
    assert settings["NoNewPrivileges"] == "yes" and settings["ProtectSystem"] == "strict"
    assert settings["ReadWritePaths"] == "/var/lib/rig-daq"
    assert settings["Environment"] == "NUMBA_CACHE_DIR=/var/lib/rig-daq/numba-cache"   # writable: compiled once
    assert settings["KillSignal"] == "SIGINT"          # a running test is stopped safely (tests/test_service_kill.py)


def test_the_deploy_configs_load():
    lab = load_config(ROOT / "deploy" / "linux" / "rig.toml")
    assert lab.service.data_dir == "/var/lib/rig-daq/runs" and lab.service.token is None   # the token: token.env
    assert load_config(ROOT / "deploy" / "rig.example.toml").plc.host == "192.168.0.10"

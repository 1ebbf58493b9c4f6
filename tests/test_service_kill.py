"""Killing the service mid-run: its files stay readable, the next start marks the run interrupted,
and the PLC (the standalone simulator at ×60, another process) releases the brake on its watchdog."""

import json
import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest

from drivers.config import PlcConfig
from drivers.s7 import PlcClient, PlcUnavailable
from rig_daq.runfolder import recover_interrupted
from tests.conftest import free_port, standalone_rig_toml


def wait_for(predicate, timeout, what):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what}")


def braking_rows(folder):
    """plc.csv's whole rows in the braking phase (the file grows a whole row at a time)."""
    lines = (folder / "plc.csv").read_text().splitlines() if (folder / "plc.csv").exists() else []
    return sum(",braking," in line for line in lines[1:])


def rig_toml(path, s7, modbus, can_port, export_dir):
    standalone_rig_toml(path, s7, modbus, can_port, export_dir, plc="reconnect_attempts = 2\nreconnect_delay_s = 0.1",
                        tail="[protocol]\nsettle_s = 1.0\nfree_roll_average_min = 0.1\n")


@pytest.mark.waits   # the standalone simulator at ×60 beside a service on real time: ~25 s, little CPU
def test_kill_mid_braking(tmp_path):
    s7, modbus, can_port = free_port(), free_port(), free_port()
    export, out, config = tmp_path / "export", tmp_path / "runs", tmp_path / "rig.toml"
    rig_toml(config, s7, modbus, can_port, export)
    sim = subprocess.Popen([sys.executable, "-m", "plc_sim", "--s7-port", str(s7), "--modbus-port", str(modbus),
                            "--export-dir", str(export), "--camera-size", "160x120", "--can-interface",
                            "socketcand", "--can-channel", str(can_port), "--speed", "60"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    service = None
    try:
        wait_for(lambda: list(export.glob("IR_*.jpg")), 30, "the simulator's first export")
        service = subprocess.Popen([sys.executable, "-m", "rig_daq", "run", "--config", str(config), "--wheel",
                                    "dual-steel", "--power", "2500", "--out", str(out), "--free-roll-h", "0.003",
                                    "--braking-h", "0.05", "--quiet"],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        run_json = wait_for(lambda: next(out.glob("*/run.json"), None), 30, "run.json")
        wait_for(lambda: json.loads(run_json.read_text()).get("phase") == "braking" or service.poll() is not None,
                 120, "the braking phase")
        assert service.poll() is None, service.communicate()[1][-2000:]
        # at ×60 beside a service on real time (README's demo): the PLC's watchdog did not trip on the way
        wait_for(lambda: braking_rows(run_json.parent) >= 3 or service.poll() is not None, 60, "3 s of braking")
        assert service.poll() is None, service.communicate()[1][-2000:]
        service.send_signal(signal.SIGKILL)
        service.wait(timeout=10)
        folder = run_json.parent
        # every file readable by pandas, data up to the kill
        plc = pd.read_csv(folder / "plc.csv")
        tcs = pd.read_csv(folder / "thermocouples.csv")
        pd.read_csv(folder / "thermal.csv")
        pd.read_csv(folder / "events.csv")
        assert (plc["phase"] == "braking").sum() >= 3 and len(tcs) > 100
        assert json.loads(run_json.read_text())["outcome"] == "running"
        # the PLC, left without a heartbeat, goes to its safe state by itself
        def safe():
            try:
                with PlcClient(PlcConfig(port=s7, read_timeout_s=1.0)) as plc_client:
                    m = plc_client.read_measurements()
            except PlcUnavailable:
                return None
            return m if m["safe_state"] and m["braking_pressure_bar"] < 0.1 else None
        m = wait_for(safe, 20, "the PLC's safe state")
        assert m["alarm_watchdog"] and not m["brake_loop_active"] and m["ppr_command_bar"] == 0
        # the next start recognises the interrupted run
        [run] = recover_interrupted(out)
        assert run.outcome == "interrupted" and run.abort_t_s > 0
        assert not (folder / "run.lock").exists()
    finally:
        if service is not None and service.poll() is None:
            service.kill()
        sim.send_signal(signal.SIGTERM)
        try:
            sim.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.kill(sim.pid, signal.SIGKILL)


def test_stopping_the_service_stops_the_test_safely(tmp_path):
    """`systemctl stop` sends SIGTERM (the unit's KillSignal is SIGINT): either way the running
    test is stopped safely and its run.json says why, before the process ends, and it ends as after
    Ctrl-C: exit 0, its exit handlers run (its fork server's socket folder removed from its TMPDIR)."""
    service = _serve(tmp_path, subprocess.PIPE)
    try:
        run_id = _braking(service)
        # systemd signals every process of the unit (KillMode=control-group): the test's worker too
        os.kill(int((tmp_path / "runs" / run_id / "run.lock").read_text()), signal.SIGINT)
        service.send_signal(signal.SIGTERM)
        out, err = service.communicate(timeout=120)
    finally:
        if service.poll() is None:
            service.kill()
    assert service.returncode == 0, err[-2000:]   # uvicorn re-raises the signal it handled, under Ctrl-C's handler
    assert list((tmp_path / "tmp").iterdir()) == []
    meta = json.loads((tmp_path / "runs" / run_id / "run.json").read_text())
    assert meta["outcome"] == "aborted" and meta["abort_reason"] == "the service was stopped (SIGTERM or Ctrl-C)"
    events = pd.read_csv(tmp_path / "runs" / run_id / "events.csv")["message"].tolist()
    assert events[-4:] == ["safe stop: brake released", "safe stop: wheel stopped", "safe stop: axle unloaded",
                           "aborted"]
    assert f"run {run_id} stopped safely: aborted" in out and "simulator (physical plant)" in out


TOKEN = "stop-token-0123456789"


def _serve(tmp_path, stdout):
    """`rig-daq serve --sim --plant physical` at ×300 (the service's way to the second plant), on a port
    of its own; its client as ``.client``."""
    import httpx

    port = free_port()
    (tmp_path / "tmp").mkdir()
    service = subprocess.Popen([sys.executable, "-m", "rig_daq", "serve", "--sim", "--plant", "physical", "--speed",
                                "300", "--port", str(port), "--data-dir", str(tmp_path / "runs")],
                               env={**os.environ, "RIG_DAQ_TOKEN": TOKEN, "TMPDIR": str(tmp_path / "tmp")},
                               stdout=stdout, stderr=subprocess.PIPE,
                               text=True)
    service.client = httpx.Client(base_url=f"http://127.0.0.1:{port}", headers={"Authorization": f"Bearer {TOKEN}"},
                                  timeout=30)
    return service


def _braking(service):
    """Start a 4 h braking test and wait for its braking phase; its run id."""
    client = service.client
    wait_for(lambda: _answers(client), 30, "the service")
    started = client.post("/runs", json={"wheel": "dual-steel", "braking_power_w": 2500, "free_roll_h": 0.02,
                                         "braking_h": 4})
    assert started.status_code == 201, started.text
    run_id = started.json()["id"]
    wait_for(lambda: client.get(f"/runs/{run_id}").json()["phase"] == "braking", 60, "braking")
    assert client.get("/rig").json()["clock"]["plant"] == "physical"   # the page says which simulator
    return run_id


def _answers(client):
    try:
        return client.get("/health").status_code == 200
    except Exception:
        return False


def test_killing_the_service_leaves_its_test_to_stop_safely(tmp_path):
    """`kill -9` of `rig-daq serve`: its test runs in a worker process (rig_daq.service.worker), which
    sees the service gone, stops the rig safely, closes the files and ends."""
    from rig_daq.service.worker import PARENT_GONE

    service = _serve(tmp_path, subprocess.DEVNULL)
    worker = None
    try:
        run_id = _braking(service)
        folder = tmp_path / "runs" / run_id
        worker = int((folder / "run.lock").read_text())   # the run folder's owner: the worker, not the service
        assert worker != service.pid
        service.send_signal(signal.SIGKILL)
        service.wait(timeout=10)
        wait_for(lambda: json.loads((folder / "run.json").read_text())["outcome"] != "running", 120, "the safe stop")
        wait_for(lambda: not _alive(worker), 30, "the worker to end")
    finally:
        if service.poll() is None:
            service.kill()
        if worker is not None and _alive(worker):
            os.kill(worker, signal.SIGKILL)
    meta = json.loads((folder / "run.json").read_text())
    assert meta["outcome"] == "aborted" and meta["abort_reason"] == PARENT_GONE
    assert meta["plant"] == "physical" and meta["simulator"]["plant"] == "physical"
    events = pd.read_csv(folder / "events.csv")["message"].tolist()
    assert events[-4:] == ["safe stop: brake released", "safe stop: wheel stopped", "safe stop: axle unloaded",
                           "aborted"]
    plc = pd.read_csv(folder / "plc.csv")
    assert plc["brake_loop_active"].iloc[-1] == 0 and plc["load_active"].iloc[-1] == 0
    assert not (folder / "run.lock").exists()


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        with open(f"/proc/{pid}/stat") as stat:   # a zombie (not yet reaped by init) has ended
            return stat.read().split(") ", 1)[1][0] != "Z"
    except FileNotFoundError:
        return False

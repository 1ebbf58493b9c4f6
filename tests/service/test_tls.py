"""HTTPS: `rig-daq serve --tls-cert/--tls-key` with a lab CA made in the test (trustme), the
clients over it with --ca, plain HTTP to the TLS port refused, bad pairs refused at start, and
the warning for plain HTTP beyond loopback."""

import json
import os
import re
import ssl
import subprocess
import sys
import time
from datetime import UTC, datetime, timedelta

import httpx
import pytest
import trustme

from rig_daq.service.tls import check_pair
from tests.conftest import free_port


@pytest.fixture
def lab_ca(tmp_path):
    ca = trustme.CA(organization_name="test lab")
    ca.cert_pem.write_to_path(str(tmp_path / "lab-ca.pem"))
    return ca


def trusting(tmp_path):
    return ssl.create_default_context(cafile=str(tmp_path / "lab-ca.pem"))


def write_pair(tmp_path, cert, name):
    crt, key = tmp_path / f"{name}.crt", tmp_path / f"{name}.key"
    cert.cert_chain_pems[0].write_to_path(str(crt))
    cert.private_key_pem.write_to_path(str(key))
    return crt, key


def serve(tmp_path, *args):
    env = {k: v for k, v in os.environ.items() if k != "RIG_DAQ_TOKEN"}
    return subprocess.Popen([sys.executable, "-m", "rig_daq", "serve", "--sim", "--speed", "100", "--data-dir",
                             str(tmp_path / "runs"), *args], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def started(proc):
    """The token the simulator's service printed, once it says where its dashboard is."""
    token = None
    for line in proc.stdout:
        if found := re.search(r"simulator token (\S+)", line):
            token = found.group(1)
        if "dashboard" in line:
            return token
    raise AssertionError(proc.stderr.read())


def wait_up(url, **kwargs):
    for _ in range(100):
        try:
            return httpx.get(f"{url}/health", timeout=2, **kwargs)
        except httpx.ConnectError:
            time.sleep(0.1)   # uvicorn binds a moment after printing: a poll of its state
    raise AssertionError(f"{url} did not answer")


def test_https_round_trip_and_plain_http_refused(tmp_path, lab_ca, cli, monkeypatch):
    crt, key = write_pair(tmp_path, lab_ca.issue_cert("127.0.0.1", "localhost"), "rig")
    port = free_port()
    proc = serve(tmp_path, "--port", str(port), "--tls-cert", str(crt), "--tls-key", str(key))
    try:
        token = started(proc)
        url = f"https://127.0.0.1:{port}"
        health = wait_up(url, verify=trusting(tmp_path))
        assert health.status_code == 200 and health.json()["warnings"] == []
        page = httpx.get(f"{url}/", verify=trusting(tmp_path))
        assert "default-src 'self'" in page.headers["content-security-policy"]
        assert page.headers["x-content-type-options"] == "nosniff"
        with pytest.raises(httpx.ConnectError):          # without the lab's CA the certificate is not trusted
            httpx.get(f"{url}/health")
        with pytest.raises(httpx.HTTPError):             # plain HTTP to the TLS port gets no answer
            httpx.get(f"http://127.0.0.1:{port}/health", timeout=5)
        env = {**os.environ, "RIG_DAQ_TOKEN": token}
        status = subprocess.run([sys.executable, "-m", "rig_daq", "status", "--url", url, "--ca",
                                 str(tmp_path / "lab-ca.pem"), "--json"], capture_output=True, text=True, env=env,
                                timeout=60)
        assert status.returncode == 0, status.stderr
        assert json.loads(status.stdout)["rig"]["state"] == "idle"
        monkeypatch.setenv("RIG_DAQ_TOKEN", token)
        untrusted = cli("status", "--url", url)                          # no --ca: what to do, not only why
        assert untrusted.returncode == 1 and "certificate verify failed" in untrusted.stderr
        assert "give the lab's CA certificate with --ca FILE" in untrusted.stderr
        rig = httpx.get(f"{url}/rig", headers={"Authorization": f"Bearer {token}"}, verify=trusting(tmp_path))
        assert rig.headers["cache-control"] == "no-store"
    finally:
        proc.terminate()
        proc.communicate(timeout=30)


def test_bad_pairs_are_refused_at_start_naming_the_file(tmp_path, lab_ca):
    crt, _ = write_pair(tmp_path, lab_ca.issue_cert("127.0.0.1"), "a")
    _, other_key = write_pair(tmp_path, lab_ca.issue_cert("127.0.0.1"), "b")
    now = datetime.now(UTC)
    old_crt, old_key = write_pair(tmp_path, lab_ca.issue_cert("127.0.0.1", not_before=now - timedelta(days=400),
                                                               not_after=now - timedelta(days=1)), "old")
    proc = serve(tmp_path, "--tls-cert", str(crt), "--tls-key", str(other_key))   # as the user meets it
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2 and f"TLS certificate {crt} and key {other_key} do not make a pair" in err, err
    for args, words in (((old_crt, old_key), f"TLS certificate {old_crt} expired on"),
                        ((crt, tmp_path / "missing.key"), "no such file"),
                        ((other_key, other_key), "do not make a pair")):
        with pytest.raises(ValueError, match=re.escape(words)):
            check_pair(*args)


def test_plain_http_beyond_loopback_is_warned_at_start_and_in_health(tmp_path):
    port = free_port()
    proc = serve(tmp_path, "--host", "0.0.0.0", "--port", str(port))
    try:
        lines = []
        for line in proc.stdout:
            lines.append(line)
            if "dashboard" in line:
                break
        assert any("warning: serving plain HTTP on 0.0.0.0" in line for line in lines), lines
        assert "plain HTTP" in wait_up(f"http://127.0.0.1:{port}").json()["warnings"][0]
    finally:
        proc.terminate()
        proc.communicate(timeout=30)

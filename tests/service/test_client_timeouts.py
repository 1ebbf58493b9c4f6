"""The client's waits: a start waits for the service to open the rig (which may take it up to
RIG_OPEN_TIMEOUT_S), and an answer that does not come is said as such, not as a server out of reach."""

import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

import rig_daq.cli.serve as client
from rig_daq.config import RIG_OPEN_TIMEOUT_S


class SlowRig(BaseHTTPRequestHandler):
    """A service that takes ``delay_s`` to answer (the rig opening on a loaded machine)."""

    delay_s = 1.5

    def do_POST(self):  # noqa: N802 (http.server's name)
        self.rfile.read(int(self.headers.get("Content-Length", 0)))
        time.sleep(self.delay_s)
        body = json.dumps({"id": "20261223T000000Z-dual-steel-2500W", "url": "/runs/x"}).encode()
        self.send_response(201)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    do_GET = do_POST

    def log_message(self, *args):
        pass


@pytest.fixture
def slow_server():
    server = ThreadingHTTPServer(("127.0.0.1", 0), SlowRig)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield server
    server.shutdown()
    server.server_close()


def test_a_start_waits_for_the_rig_to_open_and_a_late_answer_is_said_so(slow_server, cli, monkeypatch):
    monkeypatch.setenv("RIG_DAQ_TOKEN", "x" * 24)
    monkeypatch.setenv("RIG_DAQ_URL", f"http://127.0.0.1:{slow_server.server_port}")
    monkeypatch.setattr(client, "ANSWER_TIMEOUT_S", 0.5)   # the other answers' wait, shorter than the rig's opening
    assert client.START_TIMEOUT_S > RIG_OPEN_TIMEOUT_S
    started = cli("start", "--wheel", "dual-steel", "--power", "2500")
    assert started.returncode == 0 and "started 20261223T000000Z-dual-steel-2500W" in started.stdout, started
    status = cli("status")   # GET /rig waits ANSWER_TIMEOUT_S only
    assert status.returncode == 1, status
    assert "did not answer GET /rig within 0.5 s" in status.stderr and "rig-daq status" in status.stderr, status.stderr
    assert "cannot reach" not in status.stderr

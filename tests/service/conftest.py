"""A real uvicorn server on 127.0.0.1 serving the simulator."""

import json
import threading
import time

import httpx
import pytest
import uvicorn

from rig_daq.config import RigConfig
from rig_daq.service.access import proxy_options
from rig_daq.service.app import create_app
from rig_daq.service.manager import RunManager
from tests.conftest import free_port, tls_context

TOKEN = "test-token-0123456789"


class LiveServer:
    def __init__(self, data_dir, speed, config=None, users=None, **app):
        self.manager = RunManager(config or RigConfig(), data_dir, sim=True, speed=speed)
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        proxies = (config or RigConfig()).service.proxies
        self.app = create_app(self.manager, users or TOKEN, **app)
        config = uvicorn.Config(self.app, host="127.0.0.1", port=self.port,
                                log_level="warning", lifespan="off", **proxy_options(proxies))
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    def __enter__(self):
        self.thread.start()
        end = time.monotonic() + 20
        while not self.server.started:
            if time.monotonic() > end:
                raise RuntimeError("uvicorn did not start")
            time.sleep(0.05)
        return self

    def __exit__(self, *exc):
        test = self.manager.test
        if test is not None and self.manager.active:
            test.abort("test teardown")
            self.manager.wait(120)
        self.server.should_exit = True
        self.thread.join(timeout=20)
        self.manager.close()
        self.app.state.queries.close()

    def client(self, token=TOKEN):
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        return httpx.Client(base_url=self.url, headers=headers, timeout=30.0, verify=tls_context())


@pytest.fixture
def live(tmp_path):
    with LiveServer(tmp_path / "runs", speed=2000.0) as server:
        yield server


@pytest.fixture
def api(live):
    with live.client() as client:
        yield client


SHORT = {"wheel": "dual-steel", "braking_power_w": 2500, "free_roll_h": 0.1, "braking_h": 0.1, "operator": "api"}


@pytest.fixture(scope="session")
def finished(tmp_path_factory):
    """One service for the tests that only read a finished run: yields (its client, the id of a SHORT
    test that completed). Such a test must start nothing (a refused start is fine)."""
    with LiveServer(tmp_path_factory.mktemp("finished") / "runs", speed=2000.0) as server, server.client() as api:
        response = api.post("/runs", json=SHORT)
        assert response.status_code == 201, response.text
        server.manager.wait(120)
        run_id = response.json()["id"]
        assert api.get(f"/runs/{run_id}").json()["outcome"] == "completed"
        yield api, run_id
        assert not server.manager.active, "a test of finished runs started one"


def read_stream(api, run_id, query="", until="end", limit=100000, into=None):
    """The stream's events up to ``until``; ``query``: e.g. "?since=now"; ``into``: a list each is
    appended to as it comes."""
    events = [] if into is None else into
    with api.stream("GET", f"/runs/{run_id}/stream{query}", timeout=180) as response:
        assert response.status_code == 200
        assert response.headers["content-type"].startswith("text/event-stream")
        kind = None
        for line in response.iter_lines():
            if line.startswith("event: "):
                kind = line[7:]
            elif line.startswith("data: "):
                events.append((kind, json.loads(line[6:])))
                if kind == until or len(events) >= limit:
                    break
    return events

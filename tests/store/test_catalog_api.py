"""The catalog over REST, for notebooks: GET /catalog/runs with its filters and POST /catalog/sql,
read-only — every way out of the store refused with a 4xx, a row cap and a time limit."""

import dataclasses

import pytest

from rig_daq.config import RigConfig, StoreConfig
from tests.service.conftest import TOKEN, LiveServer

from .conftest import synthetic


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """A service whose data folder holds rig R1's runs and whose store holds rig R2's."""
    root = tmp_path_factory.mktemp("catalog")
    store = root / "store"
    store.mkdir()
    local = synthetic(root / "runs", 4, "R1")
    shared = synthetic(root / "elsewhere", 4, "R2", store=store)
    config = dataclasses.replace(RigConfig(), store=StoreConfig(str(store)))
    with LiveServer(root / "runs", speed=2000.0, config=config) as server, server.client() as client:
        yield client, server, local, shared


def sql(client, text):
    return client.post("/catalog/sql", json={"sql": text})


def test_the_runs_of_this_rig_and_of_the_store_with_filters(served):
    client, _, local, shared = served
    answer = client.get("/catalog/runs")
    assert answer.status_code == 200, answer.text
    body = answer.json()
    ids = {row[body["columns"].index("run_id")] for row in body["rows"]}
    assert ids == {f.name for f in local + shared}
    only = client.get("/catalog/runs", params={"rig": "R2", "wheel": "dual-steel"}).json()
    assert [r[only["columns"].index("run_id")] for r in only["rows"]] == ["synthetic-R2-000"]
    power = client.get("/catalog/runs", params={"braking_power_w": 4000}).json()
    ids = sorted(r[power["columns"].index("run_id")] for r in power["rows"])
    assert ids == ["synthetic-R1-003", "synthetic-R2-003"]
    assert client.get("/catalog/runs", params={"since": "2999-01-01"}).json()["rows"] == []
    assert len(client.get("/catalog/runs", params={"until": "2999-01-01", "outcome": "completed",
                                                   "source": "synthetic"}).json()["rows"]) == 8
    bad = client.get("/catalog/runs", params={"since": "last tuesday"})
    assert bad.status_code == 422 and "ISO time" in bad.json()["detail"]


def test_a_select_is_answered(served):
    client, *_ = served
    answer = sql(client, "SELECT rig, count(*) AS n, max(shoe_c) AS shoe FROM thermocouples GROUP BY rig ORDER BY rig")
    assert answer.status_code == 200, answer.text
    body = answer.json()
    assert body["columns"] == ["rig", "n", "shoe"] and [r[0] for r in body["rows"]] == ["R1", "R2"]
    assert body["truncated"] is False


@pytest.mark.parametrize("text, words", [
    ("SELECT * FROM read_csv('/etc/passwd')", "Permission Error"),
    ("SELECT * FROM read_text('/etc/hostname')", "Permission Error"),
    ("COPY (SELECT 1) TO '/tmp/out.csv'", "only SELECT"),
    ("EXPORT DATABASE '/tmp/db'", "only SELECT"),
    ("ATTACH '/tmp/other.duckdb' AS other", "only SELECT"),
    ("INSTALL httpfs", "only SELECT"),
    ("LOAD httpfs", "only SELECT"),
    ("SET enable_external_access = true", "only SELECT"),
    ("PRAGMA enable_profiling", "only SELECT"),
    ("CREATE TABLE t AS SELECT 1", "only SELECT"),
    ("SELECT 1; SELECT 2", "one statement at a time"),
    ("SELECT 1; COPY (SELECT 1) TO '/tmp/x.csv'", "one statement at a time"),
    ("SELEC 1", "syntax error"),
    ("SELECT * FROM nowhere", "nowhere"),
])
def test_every_way_out_of_the_store_is_refused(served, text, words):
    client, *_ = served
    answer = sql(client, text)
    assert answer.status_code == 400, answer.text
    assert words.lower() in answer.json()["detail"].lower()


def test_a_token_is_required(served):
    _, server, *_ = served
    with server.client(token=None) as anonymous:
        assert anonymous.post("/catalog/sql", json={"sql": "SELECT 1"}).status_code == 401
        assert anonymous.get("/catalog/runs").status_code == 401
    with server.client(token=TOKEN + "x") as wrong:
        assert wrong.get("/catalog/runs").status_code == 401


def test_a_row_cap_and_a_time_limit(served, monkeypatch):
    import dataclasses

    client, server, *_ = served
    import rig_daq.service.routes.catalog as app

    monkeypatch.setattr(app, "CATALOG_MAX_ROWS", 1000)
    capped = sql(client, "SELECT range AS n FROM range(5000)").json()
    assert "rows" in capped, capped
    assert len(capped["rows"]) == 1000 and capped["truncated"] is True
    pool = server.app.state.queries   # [store] query_timeout_s, as the service was given it
    monkeypatch.setattr(pool, "limits", dataclasses.replace(pool.limits, timeout_s=1.0))
    slow = sql(client, "SELECT sum(a.range * b.range) FROM range(200000) a, range(200000) b")
    assert slow.status_code == 400 and "past 1 s" in slow.json()["detail"]
    after = sql(client, "SELECT 42 AS answer").json()
    assert after.get("rows") == [[42]], after   # the service goes on

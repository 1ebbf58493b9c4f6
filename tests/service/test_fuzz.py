"""Schemathesis fuzzes every operation of the OpenAPI schema of a live server: no 5xx.

Cases come from schemathesis' Hypothesis strategies, driven here with @given: its pytest
plugin fails under pytest 9 ('Function' object has no attribute '_nodeid'), so it is not loaded
(pyproject.toml's addopts), and both are imported in the test: only the process that runs it
pays for their imports and pytest's rewriting of them (~3 CPU-s a process).
"""

import dataclasses
import itertools

import pytest

from rig_daq.config import RigConfig, StoreConfig
from rig_daq.service.users import ROLES, Directory, UsersFile
from tests.store.conftest import synthetic

from .conftest import TOKEN, LiveServer


@pytest.mark.long(cores=0.7)   # CPU-s / wall s, serially (bench/suite_cpu.py): after the busier ones
def test_no_server_errors_on_any_operation(tmp_path):
    """Every operation, with a user of every role and a wrong token, against a service with a store of
    runs (the catalog, compare, exports and reports have something to read) and a test running."""
    import schemathesis

    users = UsersFile(tmp_path / "users.json")
    tokens = [users.add(f"{role}1", role) for role in ROLES]
    store = tmp_path / "store"
    store.mkdir()
    synthetic(tmp_path / "elsewhere", 2, "R2", store=store, hours=0.2)
    synthetic(tmp_path / "runs", 2, "R1", hours=0.2)
    config = dataclasses.replace(RigConfig(), store=dataclasses.replace(StoreConfig(), root=str(store)))
    # real time: the running test mostly sleeps instead of competing for the CPU. The fuzzer sends a
    # wrong token with every case on purpose: no slowing of failed sign-ins here (test_access fires it)
    with LiveServer(tmp_path / "runs", speed=1.0, config=config, users=Directory(users.path, TOKEN),
                    failed_sign_ins=10**9, api_docs=True) as server:
        with server.client() as admin:
            running = admin.post("/runs", json={"wheel": "dual-steel", "braking_power_w": 2500, "free_roll_h": 4,
                                                "braking_h": 4})
            assert running.status_code == 201, running.text
        schema = schemathesis.openapi.from_url(f"{server.url}/openapi.json")
        operations = [result.ok() for result in schema.get_all_operations()]
        assert {(o.method.upper(), o.path) for o in operations} >= {
            ("POST", "/catalog/sql"), ("GET", "/catalog/runs"), ("GET", "/compare"), ("GET", "/runs/{run_id}/export"),
            ("GET", "/runs/{run_id}/report"), ("POST", "/users"), ("DELETE", "/users/{name}")}
        seen = set()
        for operation in operations:
            fuzz_operation(server, operation, seen, tokens)
        statuses = {status for _, _, status in seen}
        assert {200, 401, 403, 404, 422} <= statuses
        assert server.manager.active      # the fuzzer's random ids never stopped the running test


def fuzz_operation(server, operation, seen, tokens):
    from hypothesis import HealthCheck, given, settings

    turn = itertools.count()

    @given(case=operation.as_strategy())
    @settings(max_examples=16, deadline=None, suppress_health_check=list(HealthCheck), database=None,
              derandomize=True)
    def fuzz(case):
        # the first case as every role, then each case as one role in turn; every case with a wrong token
        i = next(turn)
        for token in (*(tokens if i == 0 else [tokens[i % len(tokens)]]), "not-the-token"):
            response = case.call(base_url=server.url, headers={"Authorization": f"Bearer {token}"}, timeout=30)
            assert response.status_code < 500, \
                f"{case.method} {case.formatted_path}: {response.status_code} {response.text[:300]}"
            if token not in tokens and operation.path != "/health":
                # refused before anything is looked up; or, for a path that no route matches once
                # normalised (a generated file name with "/../" in it), the router's bare 404
                assert response.status_code == 401 or (response.status_code == 404 and
                                                        response.json() == {"detail": "Not Found"}), response.text
            seen.add((operation.method.upper(), operation.path, response.status_code))

    fuzz()

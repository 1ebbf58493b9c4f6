"""Schemathesis fuzzes every operation of the OpenAPI schema of a live server: no 5xx.

Cases come from schemathesis' Hypothesis strategies, driven here with @given: its pytest
plugin does not load under pytest 9 ('Function' object has no attribute '_nodeid').
"""

import schemathesis
from hypothesis import HealthCheck, given, settings

from .conftest import TOKEN, LiveServer


def test_no_server_errors_on_any_operation(tmp_path):
    # real time: a run the fuzzer starts mostly sleeps instead of competing for the CPU
    # the fuzzer sends a wrong token with every case on purpose: no slowing of failed sign-ins here
    # (tests/service/test_access.py fires it)
    with LiveServer(tmp_path / "runs", speed=1.0, failed_sign_ins=10**9, api_docs=True) as server:
        schema = schemathesis.openapi.from_url(f"{server.url}/openapi.json")
        operations = [result.ok() for result in schema.get_all_operations()]
        assert len(operations) >= 7
        seen = set()
        for operation in operations:
            fuzz_operation(server, operation, seen)
        statuses = {status for _, _, status in seen}
        assert {200, 401, 404, 422} <= statuses


def fuzz_operation(server, operation, seen):
    @given(case=operation.as_strategy())
    @settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck), database=None,
              derandomize=True)
    def fuzz(case):
        for token in (TOKEN, "not-the-token"):
            response = case.call(base_url=server.url, headers={"Authorization": f"Bearer {token}"}, timeout=10)
            assert response.status_code < 500, \
                f"{case.method} {case.formatted_path}: {response.status_code} {response.text[:300]}"
            if token != TOKEN and operation.path != "/health":
                # refused before anything is looked up; or, for a path that no route matches once
                # normalised (a generated file name with "/../" in it), the router's bare 404
                assert response.status_code == 401 or (response.status_code == 404 and
                                                        response.json() == {"detail": "Not Found"}), response.text
            seen.add((operation.method.upper(), operation.path, response.status_code))

    fuzz()

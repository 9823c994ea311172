"""Schemathesis against /openapi.json of a real server: no request it can make gets a 5xx.

Every operation is called with generated (valid and invalid) parameters and bodies, once with the
experimenter's token and once with a participant's, and the answers must be no server error,
a documented content type, and, for the participant, never a success on an experimenter endpoint.
"""

from __future__ import annotations

import httpx
import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis import GenerationMode
from schemathesis.checks import content_type_conformance, not_a_server_error

from tests.support.live import LiveServer, server_config

LONG_RUNNING = {"POST /api/studies"}
"""Valid requests that start minutes of simulation: fuzzed with invalid bodies only (their own tests
launch small studies)."""
PUBLIC_OPERATIONS = {"/health", "/openapi.json"}
"""Paths anyone may reach; ``/api/me`` and below are the participant's own; the rest the experimenter's."""


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with LiveServer(server_config(tmp_path_factory.mktemp("openapi"))) as live:
        with live.client() as http:
            for pid in ("P01", "P02"):  # something for the path parameters to find
                response = http.post(
                    "/api/participants", json={"id": pid, "practice": 0, "trials_per_controller": 1}
                )
                assert response.status_code == 201
            live.participant_token = response.json()["token"]
        yield live


@pytest.fixture(scope="module")
def operations(server):
    schema = schemathesis.openapi.from_url(f"{server.http}/openapi.json")
    found = [result.ok() for result in schema.get_all_operations()]
    assert len(found) >= 10
    return found


def run_cases(operation, mode: GenerationMode, examples: int, test) -> None:
    """Run ``test(case)`` on ``examples`` generated cases of ``operation``."""

    @settings(max_examples=examples, deadline=None, suppress_health_check=list(HealthCheck), database=None)
    @given(case=operation.as_strategy(mode))
    def each(case):
        test(case)

    each()


@pytest.mark.parametrize("mode", [GenerationMode.POSITIVE, GenerationMode.NEGATIVE])
def test_no_generated_request_is_a_server_error(server, operations, mode):
    headers = {"Authorization": f"Bearer {server.token}"}

    def check(case):
        case.call_and_validate(
            base_url=server.http, headers=headers, checks=[not_a_server_error, content_type_conformance]
        )

    fuzzed = 0
    for operation in operations:
        if mode is GenerationMode.POSITIVE and operation.label in LONG_RUNNING:
            continue
        try:
            run_cases(operation, mode, 20, check)
            fuzzed += 1
        except Unsatisfiable:  # e.g. only a free-form path string: no invalid value exists
            assert mode is GenerationMode.NEGATIVE, operation.label
    assert fuzzed >= (len(operations) - len(LONG_RUNNING) if mode is GenerationMode.POSITIVE else 4)


def test_a_participant_token_never_succeeds_on_experimenter_endpoints(server, operations):
    headers = {"Authorization": f"Bearer {server.participant_token}"}

    def check(case):
        response = case.call(base_url=server.http, headers=headers)
        assert response.status_code < 500
        if case.path not in PUBLIC_OPERATIONS and not case.path.startswith("/api/me"):
            assert response.status_code in (403, 422), (case.method, case.path, response.status_code)

    for operation in operations:
        run_cases(operation, GenerationMode.POSITIVE, 8, check)


def test_the_document_lists_every_endpoint(server):
    paths = set(httpx.get(f"{server.http}/openapi.json").json()["paths"])
    for expected in ("/health", "/api/participants", "/api/participants/{participant_id}", "/api/me"):
        assert expected in paths

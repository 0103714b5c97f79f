"""Property-based fuzzing of the real server from its own OpenAPI document (schemathesis):
schema-valid and schema-violating requests to every operation; no answer may be a 5xx, every
error must be the ``{code, message}`` JSON shape, and documented answers must match their schemas.

Bounded for CI: a few dozen examples per operation and mode (about a minute on two cores).
"""

from __future__ import annotations

from collections.abc import Iterator

import hypothesis
import pytest
import schemathesis
from schemathesis import GenerationMode
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import response_schema_conformance
from test_service_harness import Server

MAX_EXAMPLES = 40


@pytest.fixture(scope="module")
def fuzz_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    # No workers; queue room for whatever the fuzzer manages to submit.
    s = Server(tmp_path_factory.mktemp("fuzz"), workers=0, env={"FORCEGRASP_QUEUE_MAX": "100000"})
    s.wait_ready()
    yield s
    s.stop()


@pytest.fixture(scope="module")
def api_schema(fuzz_server: Server) -> schemathesis.BaseSchema:
    schema = schemathesis.openapi.from_url(fuzz_server.url + "/openapi.json")
    schema.config.generation.update(
        modes=[GenerationMode.POSITIVE, GenerationMode.NEGATIVE],
        max_examples=MAX_EXAMPLES,
        deterministic=True,
        database="none",
    )
    return schema


def error_shape(
    ctx: object, response: schemathesis.Response, case: schemathesis.Case
) -> bool | None:
    """Every 4xx/5xx body is a JSON object with a non-empty string ``code`` and ``message``."""
    if response.status_code < 400:
        return None
    body = response.json()
    assert isinstance(body, dict), f"error body is not an object: {response.text[:200]}"
    assert isinstance(body.get("code"), str) and body["code"], body
    assert isinstance(body.get("message"), str) and body["message"], body
    return True


OPERATIONS = [
    ("GET", "/v1/health"),
    ("GET", "/v1/ready"),
    ("POST", "/v1/grasps"),
    ("POST", "/v1/stability"),
    ("POST", "/v1/labels"),
    ("GET", "/v1/hand"),
    ("GET", "/v1/jobs"),
    ("GET", "/v1/jobs/{job_id}"),
    ("DELETE", "/v1/jobs/{job_id}"),
]


def test_every_operation_is_fuzzed(api_schema: schemathesis.BaseSchema) -> None:
    found = {(r.ok().method.upper(), r.ok().path) for r in api_schema.get_all_operations()}
    assert found == set(OPERATIONS)


# schemathesis' pytest plugin (``from_fixture``) does not run under pytest 9, so the operations are
# driven through hypothesis directly: the same generated cases and checks.
@pytest.mark.parametrize("mode", [GenerationMode.POSITIVE, GenerationMode.NEGATIVE], ids=str)
@pytest.mark.parametrize(("method", "path"), OPERATIONS, ids=[f"{m} {p}" for m, p in OPERATIONS])
def test_api_never_fails_and_errors_keep_their_shape(
    api_schema: schemathesis.BaseSchema, method: str, path: str, mode: GenerationMode
) -> None:
    if mode == GenerationMode.NEGATIVE and path in ("/v1/health", "/v1/ready", "/v1/hand"):
        pytest.skip("no inputs to violate")
    op = api_schema[path][method]
    seen: dict[int, int] = {}

    @hypothesis.given(case=op.as_strategy(generation_mode=mode))
    @hypothesis.settings(
        max_examples=MAX_EXAMPLES,
        deadline=None,
        database=None,
        derandomize=True,
        suppress_health_check=list(hypothesis.HealthCheck),
        phases=[hypothesis.Phase.explicit, hypothesis.Phase.generate],
    )
    def run(case: schemathesis.Case) -> None:
        r = case.call_and_validate(
            checks=[not_a_server_error, response_schema_conformance, error_shape], timeout=30
        )
        seen[r.status_code] = seen.get(r.status_code, 0) + 1

    run()
    print(f"{method} {path} {mode}: statuses {sorted(seen.items())}")
    assert seen and all(code < 500 for code in seen), seen

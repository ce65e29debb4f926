"""API fuzzing with schemathesis against /openapi.json, with a valid token: no 5xx and every
response matches its documented schema. Short run here (GAITID_FUZZ_EXAMPLES examples per
operation, default 6); the long run is the same test with GAITID_FUZZ_EXAMPLES=200."""

from __future__ import annotations

import os
from collections.abc import Callable

import schemathesis
from hypothesis import HealthCheck, Phase, given, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import response_schema_conformance

from app.main import create_app
from app.settings import Settings
from tests.app.conftest import Account

EXAMPLES = int(os.environ.get("GAITID_FUZZ_EXAMPLES", "6"))


def fuzz(app: object, token: str, examples: int) -> dict[str, int]:
    """Every operation of the app's schema, ``examples`` generated cases each; raises on a failure."""
    schema = schemathesis.openapi.from_asgi("/openapi.json", app)
    counts: dict[str, int] = {}
    headers = {"Authorization": f"Bearer {token}"}
    for result in schema.get_all_operations():
        op = result.ok()

        @given(case=op.as_strategy())
        @settings(
            max_examples=examples,
            deadline=None,
            phases=[Phase.explicit, Phase.generate, Phase.shrink],
            suppress_health_check=list(HealthCheck),
            database=None,
        )
        def run(case: schemathesis.Case) -> None:
            case.call_and_validate(headers=headers, checks=[not_a_server_error, response_schema_conformance])
            label = case.operation.label
            counts[label] = counts.get(label, 0) + 1

        run()
    return counts


def test_api_no_5xx_and_responses_match_the_schema(
    make_settings: Callable[..., Settings], make_account: Callable[..., Account]
) -> None:
    token = make_account("lab-a").token
    counts = fuzz(create_app(make_settings(workers=0)), token, EXAMPLES)
    assert len(counts) >= 25, counts


def test_ids_beyond_the_integer_range_are_422_not_500(client, account) -> None:  # type: ignore[no-untyped-def]
    """Found by the fuzz: a path id above 2**63 raised OverflowError in SQLite (a 500)."""
    for url in ("/api/v1/trials/99999999999999999999999", "/api/v1/jobs?trial_id=99999999999999999999999"):
        r = client.get(url, headers=account.headers)
        assert r.status_code == 422 and r.json()["error"] == "invalid_input", (url, r.text)


def test_the_documented_422_body_is_the_one_sent(client, account) -> None:  # type: ignore[no-untyped-def]
    """Found by the fuzz: /openapi.json documented FastAPI's list-of-errors 422 body."""
    import jsonschema_rs

    doc = client.get("/openapi.json").json()
    schema = doc["components"]["schemas"]["HTTPValidationError"]
    body = client.post("/api/v1/subjects", json={"name": 1}, headers=account.headers).json()
    jsonschema_rs.validate(schema, body)

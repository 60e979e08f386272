"""Fuzz every operation of the OpenAPI spec in-process (schemathesis); no request may get a 5xx.

The calls carry a real API token, so they get past authentication and reach the
handlers with generated bodies, paths and queries. Bounded examples per operation keep
the run short on a shared machine.
"""

from __future__ import annotations

from pathlib import Path

import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings

from gelloforce.app.web import Settings, create_app
from gelloforce.app.web.models import ApiToken
from gelloforce.app.web.security.tokens import hash_api_token
from tests.app.conftest import ADMIN_PASSWORD

TOKEN = "gf_fuzz-token"
EXAMPLES_PER_OPERATION = 12


def test_no_operation_answers_5xx(tmp_path: Path) -> None:
    app = create_app(
        Settings(
            data_dir=tmp_path,
            start_control=False,
            viser_port=0,
            admin_password=ADMIN_PASSWORD,
            max_concurrent_jobs=1,  # fuzzed train jobs queue instead of loading the CPU
        )
    )
    failures: list[str] = []
    statuses: list[int] = []
    with TestClient(app):
        with app.state.gf.sessions.begin() as db:
            db.add(ApiToken(user_id=1, name="fuzz", token_hash=hash_api_token(TOKEN)))
        schema = schemathesis.openapi.from_asgi("/openapi.json", app)
        operations = [result.ok() for result in schema.get_all_operations()]
        assert len(operations) >= 25

        for operation in operations:

            @given(operation.as_strategy())
            @settings(
                max_examples=EXAMPLES_PER_OPERATION,
                deadline=None,
                suppress_health_check=list(HealthCheck),
                database=None,
            )
            def check(case) -> None:
                try:
                    response = case.call(headers={"Authorization": f"Bearer {TOKEN}"})
                except (
                    Exception
                ) as exc:  # an app exception surfaces here through the ASGI transport
                    failures.append(f"{case.method} {case.formatted_path} raised {exc!r}")
                    return
                statuses.append(response.status_code)
                if response.status_code >= 500:
                    failures.append(
                        f"{case.method} {case.formatted_path} -> {response.status_code}: {response.text[:200]}"
                    )

            check()
    assert len(statuses) > len(operations)
    assert any(200 <= s < 300 for s in statuses), "authentication never got through"
    assert not failures, "\n".join(failures)

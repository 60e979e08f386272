"""Issue 12: the fuzzing the schemathesis test leaves out — non-finite numbers and the page forms.

``test_openapi_fuzz.py`` sends what the OpenAPI schema allows, and JSON Schema has no
NaN. Here schemathesis's generated bodies get their numbers replaced by ``NaN``,
``Infinity`` or ``1e999999`` (sent as raw text, as a hostile client would), and the
HTML forms, which are not in the schema, get hypothesis-generated and hand-picked nasty
strings in every field. Nothing may answer 5xx; a body with a non-finite number must
get 422.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gelloforce.app.web import Settings, create_app
from gelloforce.app.web.models import ApiToken
from gelloforce.app.web.security.tokens import hash_api_token
from tests.app.conftest import ADMIN_PASSWORD, TLX_KEYS, login, study_body

TOKEN = "gf_fuzz-token"
EXAMPLES = 12
NON_FINITE = ("NaN", "Infinity", "-Infinity", "1e999999")
NASTY = (
    "", " ", "--5", "²", "٣", "1e999", "-1e999", "nan", "inf", "-0", "0x10", "1_000",
    "\x00", "a\x00b", "9" * 5000, "é" * 300, "<script>alert(1)</script>", "../../etc/passwd",
    "null", "true", "[]", "{}", "5.5", "-5", "100", "101", "  55  ",
)  # fmt: skip
_MARK = "__NONFINITE__"


def _app(tmp_path: Path) -> Any:
    return create_app(
        Settings(
            data_dir=tmp_path,
            start_control=False,
            viser_port=0,
            admin_password=ADMIN_PASSWORD,
            max_concurrent_jobs=1,
        )
    )


def _mark_numbers(value: Any, choice: int) -> tuple[Any, bool]:
    """Replace every number (not bools) with a marker; True if any was replaced."""
    if isinstance(value, bool):
        return value, False
    if isinstance(value, int | float) and (isinstance(value, int) or math.isfinite(value)):
        return f"{_MARK}{choice}", True
    if isinstance(value, dict):
        out, hit = {}, False
        for k, v in value.items():
            out[k], h = _mark_numbers(v, choice)
            hit |= h
        return out, hit
    if isinstance(value, list):
        items = [_mark_numbers(v, choice) for v in value]
        return [v for v, _ in items], any(h for _, h in items)
    return value, False


def test_schemathesis_bodies_with_non_finite_numbers_get_422(tmp_path: Path) -> None:
    app = _app(tmp_path)
    failures: list[str] = []
    sent = 0
    with TestClient(app) as client:
        with app.state.gf.sessions.begin() as db:
            db.add(ApiToken(user_id=1, name="fuzz", token_hash=hash_api_token(TOKEN)))
        app.state.gf.jobs.max_concurrent = 0  # fuzzed jobs stay queued
        schema = schemathesis.openapi.from_asgi("/openapi.json", app)
        operations = [r.ok() for r in schema.get_all_operations()]
        with_body = [op for op in operations if op.body]
        assert len(with_body) >= 10

        for operation in with_body:

            @given(case=operation.as_strategy(), choice=st.integers(0, len(NON_FINITE) - 1))
            @settings(
                max_examples=EXAMPLES,
                deadline=None,
                suppress_health_check=list(HealthCheck),
                database=None,
            )
            def check(case, choice: int) -> None:
                nonlocal sent
                marked, hit = _mark_numbers(case.body, choice)
                if not hit:
                    return
                raw = json.dumps(marked)
                raw = re.sub(rf'"{_MARK}(\d)"', lambda m: NON_FINITE[int(m.group(1))], raw)
                resp = client.request(
                    case.method,
                    case.formatted_path,
                    params=case.query,
                    content=raw,
                    headers={
                        "Authorization": f"Bearer {TOKEN}",
                        "content-type": "application/json",
                    },
                )
                sent += 1
                if resp.status_code != 422:
                    failures.append(
                        f"{case.method} {case.formatted_path} {raw[:120]} -> "
                        f"{resp.status_code}: {resp.text[:200]}"
                    )

            check()
    assert sent >= 20
    assert not failures, "\n".join(failures[:20])


def _form_strategy(fields: tuple[str, ...]) -> st.SearchStrategy[dict[str, str]]:
    value = st.one_of(st.sampled_from(NASTY), st.text(max_size=40))
    return st.fixed_dictionaries({name: value for name in fields})


def test_page_forms_never_answer_5xx(tmp_path: Path) -> None:
    app = _app(tmp_path)
    failures: list[str] = []
    with TestClient(app) as client:
        csrf = login(client)
        client.headers["X-CSRF-Token"] = csrf
        app.state.gf.jobs.max_concurrent = 0
        study_id = client.post("/api/studies", json=study_body(practice_duration_s=0)).json()["id"]
        pid = client.post(
            f"/api/studies/{study_id}/participants", json={"code": "F1", "consent": True}
        ).json()["id"]
        forms: list[tuple[str, tuple[str, ...]]] = [
            ("/studies", ("name", "task", "protocol", "practice_duration_s", "tlx_timing")
             + ("a_label", "a_law", "a_kf", "a_comp", "b_label", "b_law", "b_kf", "b_comp")),
            (f"/studies/{study_id}/participants", ("code", "consent", "age_years", "gender")
             + ("robot_experience", "teleoperation_experience")),
            (f"/participants/{pid}/session/outcome", ("success", "notes", "task_time_s")),
            (f"/participants/{pid}/session/feedback", ("feedback", "restart")),
            (f"/participants/{pid}/session/start_practice", ("restart",)),
            ("/jobs", ("kind", "train.data", "train.seed", "train.steps", "eval.run")
             + ("eval.k_f", "eval.rollouts", "eval.rollout_mode", "experiment.seeds")
             + ("experiment.dart", "experiment.miss_fraction", "experiment.diagnostic")),
        ]  # fmt: skip

        def form_check(path: str, fields: tuple[str, ...]) -> Any:
            @given(form=_form_strategy(fields))
            @settings(
                max_examples=EXAMPLES * 3,
                deadline=None,
                suppress_health_check=list(HealthCheck),
                database=None,
            )
            def check(form: dict[str, str]) -> None:
                resp = client.post(path, data=form | {"csrf_token": csrf}, follow_redirects=False)
                if resp.status_code >= 500:
                    failures.append(f"POST {path} {form!r} -> {resp.status_code}")

            return check

        for path, fields in forms:
            form_check(path, fields)()

        # The participant's form, from a fresh link, on another device without login.
        for action in ("start_practice", "end_practice", "start_trial", "end_trial"):
            client.post(f"/api/participants/{pid}/actions/{action}", json={})
        client.post(f"/api/participants/{pid}/actions/outcome", json={"success": True})
        url = client.post(f"/api/participants/{pid}/actions/tlx_link", json={}).json()["tlx_url"]
        token = url.rsplit("/", 1)[1]
        phone = TestClient(app)
        phone_csrf = re.search(
            r'name="csrf_token" value="([^"]+)"', phone.get(f"/tlx/{token}").text
        ).group(1)

        @given(form=_form_strategy(TLX_KEYS))
        @settings(
            max_examples=EXAMPLES * 4,
            deadline=None,
            suppress_health_check=list(HealthCheck),
            database=None,
        )
        def check_tlx(form: dict[str, str]) -> None:
            resp = phone.post(f"/tlx/{token}", data=form | {"csrf_token": phone_csrf})
            if resp.status_code >= 500:
                failures.append(f"POST /tlx/<token> {form!r} -> {resp.status_code}")

        check_tlx()

        login_client = TestClient(app)
        login_csrf = re.search(
            r'name="csrf_token" value="([^"]+)"', login_client.get("/login").text
        ).group(1)

        @given(form=_form_strategy(("username", "password", "next")))
        @settings(
            max_examples=EXAMPLES * 2,
            deadline=None,
            suppress_health_check=list(HealthCheck),
            database=None,
        )
        def check_login(form: dict[str, str]) -> None:
            resp = login_client.post(
                "/login", data=form | {"csrf_token": login_csrf}, follow_redirects=False
            )
            if resp.status_code >= 500:
                failures.append(f"POST /login {form!r} -> {resp.status_code}")

        check_login()
    assert not failures, "\n".join(failures[:20])

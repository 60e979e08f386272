"""Issue 12, F1-F3: hostile input gets a 4xx with a message naming the field, never a 500."""

from __future__ import annotations

import json
import re

import pytest
from fastapi.testclient import TestClient

from gelloforce.app.web.errors import safe_json_response
from tests.app.conftest import TLX_KEYS, study_body

NON_FINITE = ("NaN", "Infinity", "-Infinity", "1e999999")


def _json_operations(client: TestClient) -> list[tuple[str, str, str]]:
    """(method, path, first body property) of every operation that takes a JSON body."""
    spec = client.get("/openapi.json").json()
    schemas = spec["components"]["schemas"]
    found = []
    for path, item in spec["paths"].items():
        for method, op in item.items():
            content = op.get("requestBody", {}).get("content", {})
            if "application/json" not in content:
                continue
            schema = content["application/json"]["schema"]
            if "$ref" in schema:
                schema = schemas[schema["$ref"].rsplit("/", 1)[1]]
            field = next(iter(schema.get("properties", {"value": None})))
            concrete = re.sub(r"\{[^}]+\}", "1", path)
            found.append((method.upper(), concrete, field))
    return found


@pytest.mark.parametrize("literal", NON_FINITE)
def test_f1_non_finite_json_numbers_get_422_on_every_json_endpoint(
    authed: TestClient, literal: str
) -> None:
    operations = _json_operations(authed)
    assert len(operations) >= 10
    assert ("POST", "/api/control/kf", "k_f") in operations
    for method, path, field in operations:
        body = f'{{"{field}": {literal}}}'
        resp = authed.request(
            method, path, content=body, headers={"content-type": "application/json"}
        )
        assert resp.status_code == 422, (method, path, resp.status_code, resp.text)
        detail = resp.json()["detail"]
        assert f"body.{field}" in detail[0]["msg"], detail


def test_f1_participant_tlx_api_refuses_nan_without_login(client: TestClient) -> None:
    body = '{"mental": NaN, "physical": 5}'
    resp = client.post(
        "/api/tlx/anything", content=body, headers={"content-type": "application/json"}
    )
    assert resp.status_code == 422
    assert "body.mental" in resp.json()["detail"][0]["msg"]


def test_f1_nested_and_in_lists(authed: TestClient) -> None:
    body = json.loads(json.dumps(study_body()))
    text = json.dumps(body).replace('"k_f": 0.1', '"k_f": Infinity')
    resp = authed.post("/api/studies", content=text, headers={"content-type": "application/json"})
    assert resp.status_code == 422
    assert "body.condition_b.k_f" in resp.json()["detail"][0]["msg"]
    resp = authed.post(
        "/api/control/kf", content="[1, NaN]", headers={"content-type": "application/json"}
    )
    assert resp.status_code == 422 and "body.1" in resp.text


def test_f1_validation_errors_do_not_echo_the_input(authed: TestClient) -> None:
    """pydantic's own refusal of a value no longer carries the value (it broke rendering)."""
    resp = authed.post("/api/control/kf", json={"k_f": 1000.0})
    assert resp.status_code == 422
    detail = resp.json()["detail"][0]
    assert "input" not in detail and detail["msg"].startswith("body.k_f:")


def test_f1_error_response_cannot_fail_to_render() -> None:
    resp = safe_json_response({"detail": [{"input": float("nan"), "x": object()}]}, 422)
    assert resp.status_code == 422
    assert json.loads(resp.body)["detail"][0]["input"] == "nan"


def _tlx_token(client: TestClient) -> str:
    sid = client.post("/api/studies", json=study_body(practice_duration_s=0)).json()["id"]
    pid = client.post(
        f"/api/studies/{sid}/participants", json={"code": "P12", "consent": True}
    ).json()["id"]
    for action in ("start_practice", "end_practice", "start_trial", "end_trial"):
        client.post(f"/api/participants/{pid}/actions/{action}", json={})
    client.post(f"/api/participants/{pid}/actions/outcome", json={"success": False})
    url = client.post(f"/api/participants/{pid}/actions/tlx_link", json={}).json()["tlx_url"]
    return url.rsplit("/", 1)[1]


@pytest.mark.parametrize("value", ["--5", "²", "٣٠", "+-5", "5" * 5000, " ", "1e3"])
def test_f2_tlx_form_odd_integers_get_422_and_link_stays_usable(
    authed: TestClient, value: str
) -> None:
    token = _tlx_token(authed)
    with TestClient(authed.app) as phone:
        html = phone.get(f"/tlx/{token}").text
        csrf = re.search(r'name="csrf_token" value="([^"]+)"', html).group(1)
        form = {k: "50" for k in TLX_KEYS} | {"mental": value, "csrf_token": csrf}
        resp = phone.post(f"/tlx/{token}", data=form)
        assert resp.status_code == 422, resp.text[:300]
        assert "mental" in resp.text.lower()
        ok = phone.post(f"/tlx/{token}", data=form | {"mental": "55"})
        assert ok.status_code == 200


@pytest.mark.parametrize(
    "name",
    ["a\x00b", "a" * 2000, "a" * 2000 + ".hdf5", "x/" + "b" * 300 + ".hdf5", "../../etc/passwd"],
)
def test_f3_replay_name_with_nul_or_too_long_gets_4xx(authed: TestClient, name: str) -> None:
    resp = authed.post("/api/control/episodes/replay", params={"name": name})
    assert 400 <= resp.status_code < 500, (resp.status_code, resp.text[:200])
    assert "detail" in resp.json()


@pytest.mark.parametrize("text", ["nan", "inf", "-Infinity", "1e999"])
def test_f1_page_form_numbers_must_be_finite(text: str) -> None:
    from gelloforce.app.web.routes.pages.common import form_float
    from gelloforce.studies.errors import StudyValidationError

    with pytest.raises(StudyValidationError, match="a kf must be a finite number"):
        form_float({"a_kf": text}, "a_kf")
    assert form_float({"a_kf": "0.02"}, "a_kf") == 0.02


def test_f6_replaying_a_damaged_episode_is_422_naming_the_dataset(
    authed: TestClient, settings
) -> None:
    import h5py

    from gelloforce.episode import load_episode
    from gelloforce.episode.synthetic import write_synthetic_episode

    class LoadingViewer:  # what the real viewer does first: load the episode
        replaying = None

        def replay(self, path, name=None, speed=1.0):
            return load_episode(path, load_images=False).num_steps

        def replay_status(self):
            return {"playing": False}

        def stop(self) -> None:
            pass

    path = write_synthetic_episode(settings.episodes_dir / "operator", 0, num_steps=5)
    with h5py.File(path, "r") as file:
        offset = file["/observations/images/top"].id.get_chunk_info(2).byte_offset
    with open(path, "r+b") as raw:  # damage one frame's image data
        raw.seek(offset)
        raw.write(b"\xff" * 1000)
    authed.app.state.gf.viewer = LoadingViewer()
    resp = authed.post("/api/control/episodes/replay", params={"name": "operator/episode_0.hdf5"})
    assert resp.status_code == 422, resp.text
    assert "episode_0.hdf5" in resp.json()["detail"] and "damaged" in resp.json()["detail"]

"""Studies, participants and the guided session through the API (app/web/routes/api/studies.py)."""

from __future__ import annotations

from fastapi.testclient import TestClient

from tests.app.conftest import TLX_KEYS, run_session, study_body

RATINGS = {1: dict.fromkeys(TLX_KEYS, 40), 2: dict.fromkeys(TLX_KEYS, 60)}


def _study(client: TestClient, **overrides: object) -> int:
    resp = client.post("/api/studies", json=study_body(**overrides))
    assert resp.status_code == 201, resp.text
    return resp.json()["id"]


def _enroll(client: TestClient, study_id: int, code: str) -> dict:
    resp = client.post(
        f"/api/studies/{study_id}/participants",
        json={"code": code, "demographics": {"age_years": 30, "robot_experience": "little"}},
    )
    assert resp.status_code == 201, resp.text
    return resp.json()


def test_full_guided_sequence_reaches_done(authed: TestClient) -> None:
    sid = _study(authed)
    participant = _enroll(authed, sid, "P01")
    assert "sequence" not in participant  # allocation stays concealed from the console API
    seen = run_session(authed, participant["id"], RATINGS)
    assert seen[0] == "consent" and seen[-1] == "done"
    assert seen.count("tlx") == 2 and "feedback" in seen
    listed = authed.get(f"/api/studies/{sid}/participants").json()
    assert listed[0]["next_step"]["kind"] == "done"


def test_without_a_rig_the_console_says_so(authed: TestClient) -> None:
    sid = _study(authed)
    pid = _enroll(authed, sid, "P01")["id"]
    authed.post(f"/api/participants/{pid}/actions/consent", json={})
    resp = authed.post(f"/api/participants/{pid}/actions/start_practice", json={})
    assert "controller: no rig attached" in resp.json()["message"]
    # The participant-facing label is blind: the message never names the controller law.
    assert "fp" not in resp.json()["message"] and "Controller" in resp.json()["message"]


def test_offline_rig_stops_the_step(authed: TestClient, monkeypatch) -> None:
    """A server that owns a rig never starts a step the rig has not confirmed."""
    sid = _study(authed)
    pid = _enroll(authed, sid, "P01")["id"]
    authed.post(f"/api/participants/{pid}/actions/consent", json={})
    # The server is told it drives a rig, but no control process serves (not started).
    monkeypatch.setattr(authed.app.state.gf.settings, "start_control", True)
    resp = authed.post(f"/api/participants/{pid}/actions/start_practice", json={})
    assert resp.status_code == 409, resp.text
    assert "could not be applied" in resp.json()["detail"] and "fp" not in resp.json()["detail"]
    step = authed.get(f"/api/participants/{pid}").json()["next_step"]
    assert step["kind"] == "practice" and not step["in_progress"]


def test_conditions_are_checked_against_the_rig_limits(authed: TestClient) -> None:
    too_big = study_body(
        condition_b={"blind_label": "Controller B", "feedback_law": "fp", "k_f": 0.5}
    )
    resp = authed.post("/api/studies", json=too_big)
    assert resp.status_code == 422
    detail = resp.json()["detail"]
    assert "condition B" in detail and "[0, 0.1]" in detail and "0.02" in detail
    # Any size of wrong gets the same message naming the condition and the rig's range
    # (1e9 used to meet a schema bound of 100 first, with neither; issue 30, item 5).
    for k_f in (1e9, 0.5):
        huge = study_body(
            condition_b={"blind_label": "Controller B", "feedback_law": "fp", "k_f": k_f}
        )
        detail = authed.post("/api/studies", json=huge).json()["detail"]
        assert str(detail).startswith("condition B: k_f") and "[0, 0.1]" in str(detail)
    none_with_gain = study_body(
        name="Other",
        condition_a={"blind_label": "Controller A", "feedback_law": "none", "k_f": 0.01},
    )
    resp = authed.post("/api/studies", json=none_with_gain)
    assert resp.status_code == 422 and "k_f must be 0" in resp.json()["detail"]
    assert authed.get("/api/studies").json() == []
    # The form offers the stable maximum as condition B's default and names the range.
    page = authed.get("/studies").text
    assert 'name="b_kf" type="number" min="0" step="any" value="0.02"' in page
    assert "0 to 0.1" in page
    # ... and the study spec's practice time (studies.schemas), not a number of its own.
    from gelloforce.studies.schemas import DEFAULT_PRACTICE_DURATION_S

    assert (
        f'name="practice_duration_s" type="number" min="0" max="3600" step="1" value="{DEFAULT_PRACTICE_DURATION_S:g}"'
        in page
    )


def test_refused_study_form_keeps_what_was_typed(authed: TestClient) -> None:
    from tests.app.conftest import page_csrf

    form = {
        "csrf_token": page_csrf(authed, "/studies"),
        "name": "Nut study",
        "task": "door_opening",
        "protocol": "Greet, explain, practise twice.",
        "practice_duration_s": "90",
        "tlx_timing": "end",
        "a_label": "Controller A",
        "a_law": "none",
        "a_kf": "0",
        "b_label": "Controller B",
        "b_law": "fp",
        "b_kf": "0.5",
    }
    resp = authed.post("/studies", data=form, follow_redirects=False)
    assert resp.status_code == 422
    assert "study not created" in resp.text and "[0, 0.1]" in resp.text
    assert "Greet, explain, practise twice.</textarea>" in resp.text
    assert 'value="90"' in resp.text and 'value="0.5"' in resp.text
    assert '<option value="door_opening" selected>' in resp.text
    assert '<option value="end" selected>' in resp.text


def _study_form(client: TestClient, **fields: str) -> dict[str, str]:
    from tests.app.conftest import page_csrf

    form = {
        "csrf_token": page_csrf(client, "/studies"),
        "name": "Kf study",
        "task": "door_opening",
        "protocol": "Explain both controllers the same way.",
        "practice_duration_s": "60",
        "tlx_timing": "per_condition",
        "a_label": "Controller A",
        "a_law": "none",
        "a_kf": "0",
        "b_label": "Controller B",
        "b_law": "fp",
        "b_kf": "0.02",
    }
    form.update(fields)
    return form


def test_blank_kf_for_a_law_with_a_gain_is_a_form_error(authed: TestClient) -> None:
    """A blank k_f used to become 0: condition B ran fp at k_f 0, no force at all."""
    for law in ("fp", "fp_jacobian"):
        resp = authed.post(
            "/studies", data=_study_form(authed, b_law=law, b_kf=""), follow_redirects=False
        )
        assert resp.status_code == 422, resp.text
        assert (
            f"study not created: condition B: k_f is blank; controller {law} has a "
            "force-feedback gain" in resp.text
        )
        # What was typed is kept: the blank stays blank (not the default), and marked required.
        assert "Explain both controllers the same way.</textarea>" in resp.text
        assert 'value="60"' in resp.text
        assert f'<option value="{law}" title=' in resp.text
        assert 'name="b_kf" type="number" min="0" step="any" value="" required>' in resp.text
        assert 'name="a_kf" type="number" min="0" step="any" value="0">' in resp.text
    # Condition A too, with a gain law and a blank k_f.
    resp = authed.post(
        "/studies",
        data=_study_form(authed, a_law="fp", a_kf=" ", b_law="none", b_kf="0"),
        follow_redirects=False,
    )
    assert resp.status_code == 422 and "condition A: k_f is blank" in resp.text
    assert authed.get("/api/studies").json() == []


def test_blank_kf_for_a_law_without_a_gain_is_zero(authed: TestClient) -> None:
    resp = authed.post("/studies", data=_study_form(authed, a_kf=""), follow_redirects=False)
    assert resp.status_code == 303, resp.text
    (study,) = authed.get("/api/studies").json()
    conditions = {c["key"]: (c["feedback_law"], c["k_f"]) for c in study["conditions"]}
    assert conditions == {"A": ("none", 0.0), "B": ("fp", 0.02)}


def test_a_law_at_kf_zero_against_none_is_the_same_controller(authed: TestClient) -> None:
    resp = authed.post("/studies", data=_study_form(authed, b_kf="0"), follow_redirects=False)
    assert resp.status_code == 422, resp.text
    assert "the two conditions run the same controller (no force feedback" in resp.text
    assert 'name="b_kf" type="number" min="0" step="any" value="0" required>' in resp.text
    assert authed.get("/api/studies").json() == []


def test_study_form_marks_kf_required_where_the_law_has_a_gain(authed: TestClient) -> None:
    page = authed.get("/studies").text
    # Defaults: A runs none (k_f may stay 0), B runs fp (k_f needed).
    assert 'name="a_kf" type="number" min="0" step="any" value="0">' in page
    assert 'name="b_kf" type="number" min="0" step="any" value="0.02" required>' in page
    # The script that moves `required` when another law is chosen gets what it needs.
    assert 'data-kf="a_kf"' in page and 'data-kf="b_kf"' in page
    assert (
        'value="none" title="the original GELLO, no force feedback" data-has-gain="false"' in page
    )
    assert 'data-has-gain="true"' in page and "/static/studies.js" in page
    assert "select[data-kf]" in authed.get("/static/studies.js").text


def test_out_of_order_step_gets_409_and_changes_nothing(authed: TestClient) -> None:
    sid = _study(authed)
    pid = _enroll(authed, sid, "P01")["id"]
    resp = authed.post(f"/api/participants/{pid}/actions/start_trial", json={})
    assert resp.status_code == 409 and "next step is consent" in resp.json()["detail"]
    assert authed.get(f"/api/participants/{pid}").json()["next_step"]["kind"] == "consent"


def test_unknown_action_is_404(authed: TestClient) -> None:
    sid = _study(authed)
    pid = _enroll(authed, sid, "P01")["id"]
    resp = authed.post(f"/api/participants/{pid}/actions/teleport", json={})
    assert resp.status_code == 404 and "unknown session action" in resp.json()["detail"]


def test_outcome_needs_success(authed: TestClient) -> None:
    sid = _study(authed, practice_duration_s=0)
    pid = _enroll(authed, sid, "P01")["id"]
    for action in ("consent", "start_practice", "end_practice", "start_trial", "end_trial"):
        assert authed.post(f"/api/participants/{pid}/actions/{action}", json={}).status_code == 200
    resp = authed.post(f"/api/participants/{pid}/actions/outcome", json={"notes": "?"})
    assert resp.status_code == 422 and "success" in resp.json()["detail"]


def test_revealing_blind_label_and_duplicates_are_refused(authed: TestClient) -> None:
    bad = study_body(
        condition_b={"blind_label": "Force feedback", "feedback_law": "fp", "k_f": 0.1}
    )
    resp = authed.post("/api/studies", json=bad)
    assert resp.status_code == 422 and "reveals the controller" in resp.json()["detail"]
    _study(authed)
    dup = authed.post("/api/studies", json=study_body())
    assert dup.status_code == 422 and "already exists" in dup.json()["detail"]


def test_duplicate_participant_code_and_bad_demographics(authed: TestClient) -> None:
    sid = _study(authed)
    _enroll(authed, sid, "P01")
    again = authed.post(f"/api/studies/{sid}/participants", json={"code": "P01"})
    assert again.status_code == 422 and "already used" in again.json()["detail"]
    young = authed.post(f"/api/studies/{sid}/participants", json={"demographics": {"age_years": 3}})
    assert young.status_code == 422


def test_missing_things_are_404(authed: TestClient) -> None:
    assert authed.get("/api/studies/999").status_code == 404
    assert authed.get("/api/participants/999").status_code == 404
    assert authed.get("/api/studies/0").status_code == 422


def test_operator_cannot_change_the_condition_during_a_study_step(authed: TestClient) -> None:
    sid = _study(authed)
    pid = _enroll(authed, sid, "P01")["id"]
    authed.post(f"/api/participants/{pid}/actions/consent", json={})
    assert (
        authed.post(f"/api/participants/{pid}/actions/start_practice", json={}).status_code == 200
    )
    for path, body in (
        ("/api/control/kf", {"k_f": 0.05}),
        ("/api/control/controller", {"controller": "fp_jacobian"}),
        ("/api/control/episode/start", {}),
        ("/api/control/episode/stop", {}),
        ("/api/control/episode/discard", None),
    ):
        resp = authed.post(path, json=body) if body is not None else authed.post(path)
        assert resp.status_code == 409, (path, resp.text)
        assert "study step is in progress (P01's practice" in resp.json()["detail"]
    authed.post(f"/api/participants/{pid}/actions/end_practice", json={})
    # Between steps the operator view is free again (here: no rig, so 409 "offline").
    resp = authed.post("/api/control/kf", json={"k_f": 0.05})
    assert resp.status_code == 409 and "offline" in resp.json()["detail"]


def test_one_step_at_a_time_on_the_one_rig(authed: TestClient) -> None:
    """Starting P02 while P01 practises would switch P01's controller under them."""
    sid = _study(authed)
    first = _enroll(authed, sid, "P01")["id"]
    second = _enroll(authed, sid, "P02")["id"]
    for pid in (first, second):
        authed.post(f"/api/participants/{pid}/actions/consent", json={})
    assert (
        authed.post(f"/api/participants/{first}/actions/start_practice", json={}).status_code == 200
    )
    resp = authed.post(f"/api/participants/{second}/actions/start_practice", json={})
    assert resp.status_code == 409
    assert (
        "P01's practice" in resp.json()["detail"] and "still in progress" in resp.json()["detail"]
    )
    assert authed.get(f"/api/participants/{second}").json()["next_step"]["in_progress"] is False
    authed.post(f"/api/participants/{first}/actions/end_practice", json={})
    assert (
        authed.post(f"/api/participants/{second}/actions/start_practice", json={}).status_code
        == 200
    )


def test_session_page_does_not_show_a_revealing_study_name(authed: TestClient) -> None:
    """The participant may see the console; study names often name the controllers."""
    sid = _study(authed, name="FP vs original GELLO, pilot")
    pid = _enroll(authed, sid, "P01")["id"]
    page = authed.get(f"/participants/{pid}/session").text
    assert "FP vs original" not in page and f'href="/studies/{sid}"' in page


def test_each_condition_chooses_leader_compensation(authed: TestClient) -> None:
    """Issue 17: compensation on/off is part of a condition, on the form and in the API."""
    from tests.app.conftest import page_csrf

    page = authed.get("/studies").text
    assert '<input name="a_comp" type="checkbox">' in page  # off unless ticked
    assert '<input name="b_comp" type="checkbox">' in page
    form = {
        "csrf_token": page_csrf(authed, "/studies"),
        "name": "Weightless",
        "task": "nut_assembly",
        "practice_duration_s": "60",
        "tlx_timing": "per_condition",
        "a_label": "Controller A",
        "a_law": "fp",
        "a_kf": "0.02",
        "b_label": "Controller B",
        "b_law": "fp",
        "b_kf": "0.02",
        "b_comp": "on",  # what a browser sends for a ticked checkbox
    }
    resp = authed.post("/studies", data=form, follow_redirects=False)
    assert resp.status_code == 303, resp.text
    (study,) = authed.get("/api/studies").json()
    comp = {c["key"]: c["compensation"] for c in study["conditions"]}
    assert comp == {"A": False, "B": True}
    # A refused form comes back with the box still ticked.
    refused = form | {"name": "Other", "b_kf": "0.5", "csrf_token": page_csrf(authed, "/studies")}
    resp = authed.post("/studies", data=refused, follow_redirects=False)
    assert resp.status_code == 422
    assert '<input name="b_comp" type="checkbox" checked>' in resp.text
    assert '<input name="a_comp" type="checkbox">' in resp.text
    # The JSON API takes it per condition too; left out, it is off.
    sid = _study(
        authed,
        name="Via API",
        condition_a={"blind_label": "Controller A", "feedback_law": "none", "k_f": 0.0,
                     "compensation": True},
    )  # fmt: skip
    conditions = authed.get(f"/api/studies/{sid}").json()["conditions"]
    assert {c["key"]: c["compensation"] for c in conditions} == {"A": True, "B": False}
    resp = authed.post(
        "/api/studies",
        json=study_body(
            name="Bad",
            condition_a={"blind_label": "Controller A", "feedback_law": "none", "k_f": 0.0,
                         "compensation": "maybe"},
        ),
    )  # fmt: skip
    assert resp.status_code == 422


def test_withdraw_and_delete_a_participant_from_the_web_app(authed: TestClient) -> None:
    """Issue 30 item 19: the web app withdraws and deletes as the CLI does: withdrawn
    data stay out of the analysis, their slot is refilled, neither during the
    participant's own trial, and a deletion needs the participant's code."""
    import re

    from gelloforce.studies import get_participant_by_id

    sid = _study(authed, practice_duration_s=0)
    first = _enroll(authed, sid, "P01")
    second = _enroll(authed, sid, "P02")
    for action in ("consent", "start_practice", "end_practice", "start_trial"):
        authed.post(f"/api/participants/{second['id']}/actions/{action}", json={})
    busy = authed.post(f"/api/participants/{second['id']}/withdraw")
    assert busy.status_code == 409 and "trial" in busy.json()["detail"]
    busy = authed.delete(f"/api/participants/{second['id']}", params={"code": "P02"})
    assert busy.status_code == 409

    withdrawn = authed.post(f"/api/participants/{first['id']}/withdraw")
    assert withdrawn.status_code == 200 and withdrawn.json()["withdrawn"]
    again = authed.post(f"/api/participants/{first['id']}/withdraw")
    assert again.status_code == 422 and "already withdrawn" in again.json()["detail"]
    page = authed.get(f"/studies/{sid}").text
    row = page.split('data-code="P01"', 1)[1].split("</tr>", 1)[0]
    assert ">withdrawn<" in row and "/withdraw" not in row

    wrong = authed.delete(f"/api/participants/{first['id']}", params={"code": "P02"})
    assert wrong.status_code == 422 and "confirm with their code" in wrong.json()["detail"]
    # Through the page's form, as the experimenter does it.
    csrf = re.search(r'name="csrf_token" value="([^"]+)"', page).group(1)
    resp = authed.post(
        f"/participants/{first['id']}/delete",
        data={"csrf_token": csrf, "confirm_code": "P01"},
        follow_redirects=False,
    )
    assert resp.status_code == 303 and resp.headers["location"] == f"/studies/{sid}"
    assert "participant P01 deleted" in authed.get(f"/studies/{sid}").text
    assert authed.get(f"/api/participants/{first['id']}").status_code == 404
    with authed.app.state.gf.sessions() as db:
        assert get_participant_by_id(db, second["id"]).code == "P02"


def test_favicon_is_served(authed: TestClient) -> None:
    resp = authed.get("/favicon.ico")
    assert resp.status_code == 200 and resp.headers["content-type"].startswith("image/svg+xml")
    assert 'rel="icon"' in authed.get("/studies").text


def test_the_study_page_shows_its_conditions_and_protocol(authed: TestClient) -> None:
    """Issue 30 item 4 (second half): after creation the study page says what it
    compares: each condition's blind label, law, k_f and compensation, the order and
    the protocol text."""
    body = study_body(protocol="Sit upright.\nThree practice runs <b>first</b>.")
    body["condition_b"]["k_f"] = 0.0125
    resp = authed.post("/api/studies", json=body)
    assert resp.status_code == 201, resp.text
    sid = resp.json()["id"]
    page = authed.get(f"/studies/{sid}").text
    design = page.split('id="study-design"', 1)[1].split("</section>", 1)[0]
    row_b = design.split('data-key="B"', 1)[1].split("</tr>", 1)[0]
    assert "Controller B" in row_b and ">fp<" in row_b and ">0.0125<" in row_b
    assert "blocks of 4" in design and "NASA-TLX per condition" in design
    assert "Sit upright.\nThree practice runs &lt;b&gt;first&lt;/b&gt;." in design

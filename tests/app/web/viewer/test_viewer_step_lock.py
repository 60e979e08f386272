"""Issue 28 item 2 (the step-lock half): the 3D view's drag handle moves nothing while a
study step is in progress. Viser has no login, so any client of its port could drag
the handle; during P02's trial the follower moved 0.46 rad while the API refused k_f."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from gelloforce.app.web.viewer import start_viewer
from tests.app.browser_support import free_port
from tests.app.conftest import study_body
from tests.waiting import wait_for

HOME = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]


def test_the_drag_handle_is_locked_during_a_study_step(authed: TestClient) -> None:
    state = authed.app.state.gf
    settings = state.settings.model_copy(update={"viser_port": free_port()})
    viewer = start_viewer(state, settings)
    assert viewer is not None
    try:
        sid = authed.post("/api/studies", json=study_body(practice_duration_s=0)).json()["id"]
        pid = authed.post(
            f"/api/studies/{sid}/participants", json={"code": "P02", "consent": True}
        ).json()["id"]
        assert authed.post(f"/api/participants/{pid}/actions/start_practice", json={}).is_success
        with pytest.raises(PermissionError, match="P02's practice"):
            viewer._hand_target(HOME, 0.0)
        assert authed.post(f"/api/participants/{pid}/actions/end_practice", json={}).is_success

        def unlocked() -> bool:
            try:
                viewer._hand_target(HOME, 0.0)
            except PermissionError:
                return False
            except Exception:  # no control process here: the rig is offline, not locked
                return True
            return True

        wait_for(unlocked, 10.0, "the handle unlocked after the step")
    finally:
        viewer.stop()

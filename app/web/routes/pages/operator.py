"""The operator view: Viser 3D iframe, live torque/current plots, rig controls, episodes."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import Response

from gelloforce.app.web.deps import CurrentUser, State
from gelloforce.app.web.routes.api.control import OPERATOR_DATASET
from gelloforce.app.web.routes.pages.common import render
from gelloforce.app.web.security.sessions import SESSION_ID_KEY, session_id_hash

router = APIRouter(include_in_schema=False)


@router.get("/operator")
def operator_page(request: Request, user: CurrentUser, state: State) -> Response:
    settings = state.settings
    viser_url = None
    if state.viewer is not None:
        host = request.url.hostname or settings.host
        viser_url = state.viewer.url(host, session_id_hash(request.session.get(SESSION_ID_KEY)))
    context = {
        "viser_url": viser_url,
        "health": state.rig.health(),
        "cameras": settings.control_cameras if settings.start_control else "",
        # Where the Record button writes (see routes/api/control.py), relative to data_dir:
        # the train form takes it as it is.
        "dataset": OPERATOR_DATASET,
    }
    return render(request, "operator.html", context)

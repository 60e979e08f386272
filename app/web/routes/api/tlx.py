"""The participant's NASA-TLX answers by one-time link (no login: the link is the credential)."""

from __future__ import annotations

from fastapi import APIRouter

from gelloforce.app.web.deps import DbSession
from gelloforce.app.web.schemas.studies import TLXSubmit

router = APIRouter(prefix="/api/tlx", tags=["tlx"])


@router.post("/{token}", status_code=201)
def submit(token: str, body: TLXSubmit, db: DbSession) -> dict[str, str]:
    """Store the six ratings and consume the link; a used or unknown link gets 410.

    Nothing about the participant or anyone else is returned.
    """
    from gelloforce.studies import submit_tlx_with_token

    submit_tlx_with_token(db, token, body.model_dump())
    return {"detail": "thank you, your answers were recorded"}

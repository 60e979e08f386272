"""The participant's NASA-TLX form, opened on their own device from a one-time link.

No login: the unguessable token is the credential, and it opens exactly one form. The
page shows the blind condition label and the six scales, nothing about other
participants, the study or the controllers.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from fastapi import APIRouter, Request
from fastapi.responses import Response

from gelloforce.app.web.deps import CsrfChecked, DbSession, Form
from gelloforce.app.web.routes.pages.common import render

if TYPE_CHECKING:
    from gelloforce.studies.tlx import Subscale

router = APIRouter(include_in_schema=False)


def _subscales() -> tuple[Subscale, ...]:
    from gelloforce.studies import SUBSCALES

    return SUBSCALES


def _rating(text: object) -> int | None:
    """A slider's value as an int, or None (refused by validation with the scale's name).

    Only ASCII digits with an optional sign: ``str.isdigit`` also accepts ``²`` and
    ``int`` refuses ``--5``, which made both a 500.
    """
    if not isinstance(text, str):
        return None
    value = text.strip()
    digits = value[1:] if value[:1] in "+-" else value
    if not (0 < len(digits) <= 6 and digits.isascii() and digits.isdigit()):
        return None
    return int(value)


@router.get("/tlx/{token}")
def tlx_form(request: Request, token: str, db: DbSession) -> Response:
    from gelloforce.studies import resolve_tlx_token
    from gelloforce.studies.errors import TokenError

    try:
        _participant, condition = resolve_tlx_token(db, token)
    except TokenError as exc:
        return render(request, "tlx_closed.html", {"message": str(exc)}, status_code=410)
    return render(
        request,
        "tlx.html",
        {"token": token, "label": condition.blind_label, "subscales": _subscales()},
    )


@router.post("/tlx/{token}")
def tlx_submit(request: Request, form: Form, token: str, db: DbSession, _: CsrfChecked) -> Response:
    from gelloforce.studies import resolve_tlx_token, submit_tlx_with_token
    from gelloforce.studies.errors import DuplicateSubmissionError, TLXValidationError, TokenError

    ratings: dict[str, object] = {}
    for s in _subscales():
        text = form.get(s.key)
        # The sliders have no default position that counts as an answer: an untouched
        # slider sends an empty value, which validation refuses with its name.
        ratings[s.key] = _rating(text)
    try:
        submit_tlx_with_token(db, token, ratings)
    except (TokenError, DuplicateSubmissionError) as exc:
        return render(request, "tlx_closed.html", {"message": str(exc)}, status_code=410)
    except TLXValidationError as exc:
        _p, condition = resolve_tlx_token(db, token)
        return render(
            request,
            "tlx.html",
            {
                "token": token,
                "label": condition.blind_label,
                "subscales": _subscales(),
                "error": str(exc),
                "values": ratings,
            },
            status_code=422,
        )
    return render(request, "tlx_thanks.html")

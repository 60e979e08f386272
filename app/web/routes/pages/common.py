"""Helpers shared by the page routers: rendering, flash messages, form parsing."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from fastapi import Request
from fastapi.responses import HTMLResponse, RedirectResponse

if TYPE_CHECKING:
    from collections.abc import Mapping

FLASH_KEY = "flash"


def render(
    request: Request,
    template: str,
    context: Mapping[str, object] | None = None,
    status_code: int = 200,
) -> HTMLResponse:
    """Render ``template`` with the user, the pending flash messages and ``context``."""
    flashes = request.session.pop(FLASH_KEY, [])
    ctx = {"flashes": flashes, "user": getattr(request.state, "user", None), **(context or {})}
    return request.app.state.templates.TemplateResponse(
        request, template, ctx, status_code=status_code
    )


def flash(request: Request, message: str, level: str = "info") -> None:
    messages = list(request.session.get(FLASH_KEY, []))
    messages.append({"level": level, "text": message})
    request.session[FLASH_KEY] = messages[-5:]


def redirect(url: str) -> RedirectResponse:
    """303 after a POST, so a reload does not resubmit the form."""
    return RedirectResponse(url, status_code=303)


def form_str(form: Mapping[str, object], name: str, default: str = "") -> str:
    value = form.get(name, default)
    return value.strip() if isinstance(value, str) else default


def form_float(form: Mapping[str, object], name: str, default: float | None = None) -> float | None:
    from gelloforce.studies.errors import StudyValidationError

    text = form_str(form, name)
    if not text:
        return default
    try:
        value = float(text)
    except ValueError:
        raise StudyValidationError(
            f"{name.replace('_', ' ')} must be a number, got {text[:40]!r}"
        ) from None
    if not math.isfinite(value):  # "nan", "inf", "1e999" all parse
        raise StudyValidationError(
            f"{name.replace('_', ' ')} must be a finite number, got {text[:40]!r}"
        )
    return value


def form_int(form: Mapping[str, object], name: str, default: int | None = None) -> int | None:
    from gelloforce.studies.errors import StudyValidationError

    text = form_str(form, name)
    if not text:
        return default
    try:
        return int(text)
    except ValueError:
        raise StudyValidationError(
            f"{name.replace('_', ' ')} must be a whole number, got {text[:40]!r}"
        ) from None

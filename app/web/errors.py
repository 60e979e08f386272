"""Map every expected failure to a 4xx with a clear message; nothing reaches the client as a crash.

API requests (``/api/...``) get JSON ``{"detail": "..."}``; page requests get a small HTML
error page (or a redirect to the login page when they are not logged in).
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TypedDict
from urllib.parse import quote

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, RedirectResponse, Response
from starlette.exceptions import HTTPException as StarletteHTTPException

from gelloforce.app.web.jobs.kinds import JobParamsError
from gelloforce.app.web.jobs.runner import JobNotFound, JobStateError
from gelloforce.app.web.supervisor import RigOffline

log = logging.getLogger(__name__)


class LoginRequired(Exception):
    """No valid session cookie or bearer token."""


class CsrfFailed(Exception):
    """A state-changing request from a page without the session's CSRF token."""


class Forbidden(Exception):
    """Logged in, but the account's role may not do this."""


def wants_html(request: Request) -> bool:
    path = request.url.path
    return not (path.startswith("/api/") or path.startswith("/ws/") or path == "/openapi.json")


def _finite(value: object) -> object:
    """``value`` with every non-finite float replaced by its name, so JSON can carry it."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {str(k): _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if value is None or isinstance(value, (str, int, float, bool)):
        return value
    return str(value)


def safe_json_response(
    content: object, status_code: int, headers: Mapping[str, str] | None = None
) -> Response:
    """A JSON response that cannot fail to render: an error handler must never raise."""
    try:
        body = json.dumps(_finite(content), ensure_ascii=False, allow_nan=False)
    except (TypeError, ValueError, RecursionError):
        body = json.dumps({"detail": "the error could not be described"})
    return Response(body, status_code=status_code, headers=headers, media_type="application/json")


def _error_response(request: Request, status: int, detail: str) -> Response:
    if wants_html(request):
        templates = request.app.state.templates
        return templates.TemplateResponse(
            request, "error.html", {"status": status, "detail": detail}, status_code=status
        )
    return safe_json_response({"detail": detail}, status)


class ValidationDetail(TypedDict):
    """One entry of a 422's ``detail``: pydantic's error type, location and message."""

    type: str
    loc: list[int | str]
    msg: str


def validation_details(exc: RequestValidationError) -> list[ValidationDetail]:
    """pydantic's errors without the offending input (it may be NaN, huge, or a secret)."""
    details: list[ValidationDetail] = []
    for error in exc.errors():
        loc = [p if isinstance(p, int) else str(p) for p in error.get("loc", ())]
        where = ".".join(str(p) for p in loc)
        msg = str(error.get("msg", "invalid value"))
        details.append(
            {
                "type": str(error.get("type", "")),
                "loc": loc,
                "msg": f"{where}: {msg}" if where else msg,
            }
        )
    return details


def _validation_error(request: Request, exc: Exception) -> Response:
    if not isinstance(exc, RequestValidationError):  # pragma: no cover - registered for it only
        return _unexpected(request, exc)
    try:
        details = validation_details(exc)
    except Exception:  # the handler itself must not fail
        details = [{"type": "invalid", "loc": [], "msg": "invalid request"}]
    if wants_html(request):
        return _error_response(request, 422, "; ".join(d["msg"] for d in details))
    return safe_json_response({"detail": details}, 422)


def _handler(status: int) -> Callable[[Request, Exception], Response]:
    def handle(request: Request, exc: Exception) -> Response:
        return _error_response(request, status, str(exc) or exc.__class__.__name__)

    return handle


def _login_required(request: Request, exc: Exception) -> Response:
    if wants_html(request):
        target = request.url.path + (f"?{request.url.query}" if request.url.query else "")
        return RedirectResponse(f"/login?next={quote(target)}", status_code=303)
    return JSONResponse(
        {"detail": "login required: send the session cookie or 'Authorization: Bearer <token>'"},
        status_code=401,
        headers={"WWW-Authenticate": "Bearer"},
    )


def _storage_error(request: Request, exc: Exception) -> Response:
    """A database or file error: a full disk is a 507 that says so, the rest a 500."""
    from gelloforce.app.web.access_log import redact_path
    from gelloforce.app.web.disk_errors import disk_full_message, is_disk_full

    settings = getattr(request.app.state, "settings", None)
    data_dir = Path(getattr(settings, "data_dir", Path(".")))
    if not is_disk_full(exc, data_dir):
        return _unexpected(request, exc)
    log.error("disk full on %s %s: %s", request.method, redact_path(request.url.path), exc)
    return _error_response(request, 507, disk_full_message(data_dir))


def _unexpected(request: Request, exc: Exception) -> Response:
    from gelloforce.app.web.access_log import redact_path

    # The path may carry a live TLX link's token: never into the log.
    log.exception("unhandled error on %s %s", request.method, redact_path(request.url.path))
    response = _error_response(
        request, 500, f"internal error ({exc.__class__.__name__}); see the server log"
    )
    # Starlette re-raises after this answer and the server then drops the connection:
    # say so, so a kept-alive client opens a new one instead of meeting a reset.
    response.headers["Connection"] = "close"
    return response


def _http_exception(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, StarletteHTTPException)  # registered for that class only
    if wants_html(request) and exc.status_code >= 400:
        return _error_response(request, exc.status_code, str(exc.detail))
    return safe_json_response({"detail": exc.detail}, exc.status_code, headers=exc.headers)


def install_error_handlers(app: FastAPI) -> None:
    """Register the mapping below; library errors are imported lazily where they live."""
    from gelloforce.studies.errors import (
        DuplicateSubmissionError,
        NotFoundError,
        StepOrderError,
        StudyError,
        TokenError,
    )

    app.add_exception_handler(LoginRequired, _login_required)
    app.add_exception_handler(StarletteHTTPException, _http_exception)
    app.add_exception_handler(RequestValidationError, _validation_error)
    table: dict[type[Exception], int] = {
        CsrfFailed: 403,
        Forbidden: 403,
        NotFoundError: 404,
        JobNotFound: 404,
        TokenError: 410,
        DuplicateSubmissionError: 409,
        StepOrderError: 409,
        JobStateError: 409,
        RigOffline: 409,
        StudyError: 422,
        JobParamsError: 422,
    }
    try:
        from gelloforce.control.ipc import ControlError, ControlTimeout

        table[ControlError] = 409
        table[ControlTimeout] = 504
    except ImportError:  # the control package is optional for the console
        pass
    try:  # a damaged or partial episode (replay, datasets): its one-line reason, not a 500
        from gelloforce.episode.reader import IncompleteEpisodeError

        table[IncompleteEpisodeError] = 422
    except ImportError:  # pragma: no cover - h5py missing
        pass
    for exc_type, status in table.items():
        app.add_exception_handler(exc_type, _handler(status))
    from sqlalchemy.exc import OperationalError

    for storage in (OperationalError, OSError):  # a full disk: 507 naming the folder
        app.add_exception_handler(storage, _storage_error)
    app.add_exception_handler(Exception, _unexpected)

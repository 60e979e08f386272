"""Login and logout pages."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import Response
from sqlalchemy import select

from gelloforce.app.web.deps import CsrfChecked, DbSession, Form, State
from gelloforce.app.web.models import User
from gelloforce.app.web.routes.pages.common import flash, form_str, redirect, render
from gelloforce.app.web.security.csrf import rotate_csrf_token
from gelloforce.app.web.security.sessions import (
    SESSION_ID_KEY,
    check_login,
    end_session,
    revoke_session_tokens,
    start_session,
)

router = APIRouter(include_in_schema=False)


def safe_next(target: str) -> str:
    """Only same-site paths: an open redirect after login would help phishing."""
    return target if target.startswith("/") and not target.startswith("//") else "/"


@router.get("/login")
def login_page(request: Request, next: str = "/") -> Response:
    return render(request, "login.html", {"next": safe_next(next)})


@router.post("/login")
def login(request: Request, form: Form, db: DbSession, state: State, _: CsrfChecked) -> Response:
    username, password = form_str(form, "username"), str(form.get("password", ""))
    target = safe_next(form_str(form, "next", "/"))
    address = request.client.host if request.client else "unknown"
    throttle = state.login_throttle
    wait_s = throttle.retry_after_s(username, address)
    if wait_s > 0:
        # Refused before the password is even looked at: a right guess gets no hint.
        response = render(
            request,
            "login.html",
            {"next": target, "error": f"too many failed logins; try again in {wait_s:.0f} s"},
            status_code=429,
        )
        response.headers["Retry-After"] = str(max(1, round(wait_s)))
        return response
    user = db.scalar(select(User).where(User.username == username))
    if not check_login(user, password) or user is None:
        throttle.failed(username, address)
        return render(
            request,
            "login.html",
            {"next": target, "error": "wrong username or password"},
            status_code=401,
        )
    throttle.succeeded(username)
    end_session(db, request.session.get(SESSION_ID_KEY))
    request.session.clear()
    request.session[SESSION_ID_KEY] = start_session(db, user, state.settings.session_max_age_s)
    rotate_csrf_token(request)
    return redirect(target)


@router.post("/logout")
def logout(request: Request, db: DbSession, _: CsrfChecked) -> Response:
    """Deletes the server-side session: the cookie, or a copy of it, opens nothing after,
    and neither does any API token that session made."""
    raw = request.session.get(SESSION_ID_KEY)
    if isinstance(raw, str):
        revoke_session_tokens(db, raw)
    end_session(db, raw)
    request.session.clear()
    rotate_csrf_token(request)
    flash(request, "logged out")
    return redirect("/login")

"""FastAPI dependencies as ``Annotated`` aliases: the app state, a DB session, the current user."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, HTTPException, Path, Request
from sqlalchemy import select
from sqlalchemy.orm import Session
from starlette.datastructures import FormData

from gelloforce.app.web.errors import CsrfFailed, LoginRequired
from gelloforce.app.web.models import ApiToken, User, utcnow
from gelloforce.app.web.security.csrf import FORM_FIELD, HEADER, csrf_matches
from gelloforce.app.web.security.scopes import parse_scopes, refusal
from gelloforce.app.web.security.sessions import SESSION_ID_KEY, session_user
from gelloforce.app.web.security.tokens import hash_api_token
from gelloforce.app.web.state import AppState

SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})


def get_state(request: Request) -> AppState:
    return request.app.state.gf


State = Annotated[AppState, Depends(get_state)]


def get_db(state: State) -> Iterator[Session]:
    with state.sessions() as db:
        yield db


DbSession = Annotated[Session, Depends(get_db)]


def _bearer_user(request: Request, db: Session) -> User | None:
    """The token's user, once the token may do this request (403 naming the scope it
    lacks); None without a usable token."""
    header = request.headers.get("authorization", "")
    scheme, _, token = header.partition(" ")
    if scheme.lower() != "bearer" or not token.strip():
        return None
    row = db.scalar(select(ApiToken).where(ApiToken.token_hash == hash_api_token(token.strip())))
    if row is not None and not row.usable(utcnow()):
        row = None  # revoked or expired: as if unknown
    user = db.get(User, row.user_id) if row is not None else None
    db.commit()
    if row is not None and user is not None:
        refused = refusal(request.method, request.url.path, parse_scopes(row.scopes))
        if refused is not None:
            raise HTTPException(403, refused)
    return user


async def _check_csrf(request: Request) -> None:
    """Cookie-authenticated writes must echo the CSRF token (header or form field)."""
    presented = request.headers.get(HEADER)
    if presented is None:
        content_type = request.headers.get("content-type", "")
        if content_type.startswith(("application/x-www-form-urlencoded", "multipart/form-data")):
            form = await request.form()  # cached by Starlette: the endpoint reads it again
            value = form.get(FORM_FIELD)
            presented = value if isinstance(value, str) else None
    if not csrf_matches(request, presented):
        raise CsrfFailed("missing or wrong CSRF token: reload the page and try again")


def _has_bearer(request: Request) -> bool:
    return request.headers.get("authorization", "").lower().startswith("bearer ")


async def _cookie_write_guard(request: Request) -> None:
    """Before any database work: a cookie-authenticated write must carry the CSRF token.

    This dependency is async (it may read the form) and touches no database, so the
    event loop never waits on SQLite; the user lookup below runs in the thread pool.
    """
    if _has_bearer(request) or request.method in SAFE_METHODS:
        return
    if not isinstance(request.session.get(SESSION_ID_KEY), str):
        raise LoginRequired("login required")
    await _check_csrf(request)


def require_user(
    request: Request, db: DbSession, _guard: Annotated[None, Depends(_cookie_write_guard)]
) -> User:
    """The logged-in user, by bearer token (scripts) or session cookie (browsers).

    A plain ``def``: FastAPI runs it in the thread pool, because the SQLite write lock
    (the studies engine begins every transaction with BEGIN IMMEDIATE) may make it wait,
    and waiting on the event loop would stall every other request.
    """
    user = _bearer_user(request, db)
    if user is None:
        if _has_bearer(request):
            raise LoginRequired("unknown bearer token")
        # The cookie names a server-side session; logout deleted it (F8).
        user = session_user(db, request.session.get(SESSION_ID_KEY))
        # End the read transaction now: the route may open sessions of its own.
        db.commit()
        if user is None:
            raise LoginRequired("login required")
    request.state.user = user
    return user


async def require_csrf(request: Request) -> None:
    """For anonymous forms (login, participant TLX): the session must have issued the token."""
    if request.method not in SAFE_METHODS:
        await _check_csrf(request)


async def read_form(request: Request) -> FormData:
    """The submitted form, parsed on the event loop so the route itself can be a plain def."""
    return await request.form()


CurrentUser = Annotated[User, Depends(require_user)]
CsrfChecked = Annotated[None, Depends(require_csrf)]
Form = Annotated[FormData, Depends(read_form)]


#: A database id in a URL: bounded, so an absurd number gets 422, not a driver overflow.
Id = Annotated[int, Path(ge=1, le=2**53)]

"""API authentication: who am I, and bearer tokens for scripts (mint, list, revoke)."""

from __future__ import annotations

from datetime import timedelta

from fastapi import APIRouter, HTTPException, Request
from sqlalchemy import select

from gelloforce.app.web.deps import CurrentUser, DbSession, Id
from gelloforce.app.web.models import ApiToken, User, utcnow
from gelloforce.app.web.schemas.users import TokenCreate, TokenInfo, TokenPublic, UserPublic
from gelloforce.app.web.security.passwords import verify_password
from gelloforce.app.web.security.scopes import TOKEN_SCOPES, format_scopes, parse_scopes
from gelloforce.app.web.security.sessions import SESSION_ID_KEY
from gelloforce.app.web.security.tokens import hash_api_token, new_api_token

router = APIRouter(prefix="/api", tags=["auth"])


@router.get("/users/me", response_model=UserPublic)
def read_me(user: CurrentUser) -> UserPublic:
    return UserPublic.model_validate(user)


@router.post("/tokens", response_model=TokenPublic, status_code=201)
def create_token(
    body: TokenCreate, request: Request, user: CurrentUser, db: DbSession
) -> TokenPublic:
    """A bearer token for ``Authorization: Bearer <token>``; shown once, stored hashed.

    Needs the account's password again (401 otherwise), expires after ``ttl_days``, is
    revoked when the login session that made it logs out, and may do only what its
    ``scopes`` allow (``read`` unless more are asked for; app/web/security/scopes.py)."""
    if not verify_password(body.password, user.password_hash):
        raise HTTPException(401, "wrong password: a token needs the account's password again")
    token = new_api_token()
    raw_session = request.session.get(SESSION_ID_KEY) if "session" in request.scope else None
    expires_at = utcnow() + timedelta(days=body.ttl_days)
    row = ApiToken(
        user_id=user.id,
        name=body.name,
        token_hash=hash_api_token(token),
        expires_at=expires_at,
        session_hash=hash_api_token(raw_session) if isinstance(raw_session, str) else None,
        scopes=format_scopes(body.scopes),
    )
    db.add(row)
    db.commit()
    return TokenPublic(
        token=token,
        name=body.name,
        id=row.id,
        expires_at=expires_at,
        scopes=sorted(parse_scopes(row.scopes), key=list(TOKEN_SCOPES).index),
    )


def _info(row: ApiToken, owner: str) -> TokenInfo:
    return TokenInfo(
        id=row.id,
        name=row.name,
        user=owner,
        created_at=row.created_at,
        expires_at=row.expires_at,
        revoked_at=row.revoked_at,
        active=row.usable(utcnow()),
        scopes=sorted(parse_scopes(row.scopes), key=list(TOKEN_SCOPES).index),
    )


@router.get("/tokens", response_model=list[TokenInfo])
def list_tokens(user: CurrentUser, db: DbSession) -> list[TokenInfo]:
    """The caller's tokens; the admin sees everyone's."""
    query = select(ApiToken, User.username).join(User, ApiToken.user_id == User.id)
    if user.role != "admin":
        query = query.where(ApiToken.user_id == user.id)
    return [_info(row, name) for row, name in db.execute(query.order_by(ApiToken.id))]


@router.delete("/tokens/{token_id}", response_model=TokenInfo)
def revoke_token(token_id: Id, user: CurrentUser, db: DbSession) -> TokenInfo:
    """Revoke a token now (its owner or the admin); it opens nothing afterwards."""
    row = db.get(ApiToken, token_id)
    if row is None or (row.user_id != user.id and user.role != "admin"):
        raise HTTPException(404, f"no token {token_id}")
    if row.revoked_at is None:
        row.revoked_at = utcnow()
        db.commit()
    owner = db.get(User, row.user_id)
    return _info(row, owner.username if owner else "?")

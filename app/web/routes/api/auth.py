"""API authentication: who am I, and bearer tokens for scripts."""

from __future__ import annotations

from fastapi import APIRouter

from gelloforce.app.web.deps import CurrentUser, DbSession
from gelloforce.app.web.models import ApiToken
from gelloforce.app.web.schemas.users import TokenCreate, TokenPublic, UserPublic
from gelloforce.app.web.security.tokens import hash_api_token, new_api_token

router = APIRouter(prefix="/api", tags=["auth"])


@router.get("/users/me", response_model=UserPublic)
def read_me(user: CurrentUser) -> UserPublic:
    return UserPublic.model_validate(user)


@router.post("/tokens", response_model=TokenPublic, status_code=201)
def create_token(body: TokenCreate, user: CurrentUser, db: DbSession) -> TokenPublic:
    """A bearer token for ``Authorization: Bearer <token>``; shown once, stored hashed."""
    token = new_api_token()
    db.add(ApiToken(user_id=user.id, name=body.name, token_hash=hash_api_token(token)))
    db.commit()
    return TokenPublic(token=token, name=body.name)

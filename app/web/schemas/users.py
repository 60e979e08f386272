"""Accounts and API tokens as the API shows them."""

from __future__ import annotations

from datetime import datetime
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from gelloforce.app.web.security.scopes import DEFAULT_SCOPES, TOKEN_SCOPES

#: A scope's name, from the one table (``TOKEN_SCOPES``).
TokenScope = Literal["read", "studies", "control", "jobs", "tokens"]


class UserPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    username: str
    role: str
    created_at: datetime


#: How long a token lives at most, and by default.
MAX_TOKEN_DAYS = 365
DEFAULT_TOKEN_DAYS = 30


def _default_scopes() -> list[TokenScope]:
    return [scope for scope in TOKEN_SCOPE_NAMES if scope in DEFAULT_SCOPES]


#: The scopes, as TokenScope values.
TOKEN_SCOPE_NAMES: tuple[TokenScope, ...] = ("read", "studies", "control", "jobs", "tokens")
assert tuple(TOKEN_SCOPES) == TOKEN_SCOPE_NAMES


class TokenCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(default="", max_length=100)
    password: str = Field(min_length=1, max_length=1024)
    """The account's password again: a stolen session cookie alone mints no credential
    that outlives the session."""
    ttl_days: float = Field(default=DEFAULT_TOKEN_DAYS, gt=0, le=MAX_TOKEN_DAYS)
    scopes: list[TokenScope] = Field(
        default_factory=lambda: _default_scopes(), min_length=1, max_length=len(TOKEN_SCOPES)
    )
    """What the token may do (app/web/security/scopes.py); ``read`` unless more is asked."""


class TokenPublic(BaseModel):
    token: str
    """Shown once; only its hash is stored."""
    name: str
    id: int
    expires_at: datetime
    scopes: list[str]


class TokenInfo(BaseModel):
    """A token as its owner (or the admin) sees it in the list: never the token itself."""

    id: int
    name: str
    user: str
    created_at: datetime
    expires_at: datetime | None
    revoked_at: datetime | None
    active: bool
    scopes: list[str]

"""Accounts and API tokens as the API shows them."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, ConfigDict, Field


class UserPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    username: str
    role: str
    created_at: datetime


#: How long a token lives at most, and by default.
MAX_TOKEN_DAYS = 365
DEFAULT_TOKEN_DAYS = 30


class TokenCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(default="", max_length=100)
    password: str = Field(min_length=1, max_length=1024)
    """The account's password again: a stolen session cookie alone mints no credential
    that outlives the session."""
    ttl_days: float = Field(default=DEFAULT_TOKEN_DAYS, gt=0, le=MAX_TOKEN_DAYS)


class TokenPublic(BaseModel):
    token: str
    """Shown once; only its hash is stored."""
    name: str
    id: int
    expires_at: datetime


class TokenInfo(BaseModel):
    """A token as its owner (or the admin) sees it in the list: never the token itself."""

    id: int
    name: str
    user: str
    created_at: datetime
    expires_at: datetime | None
    revoked_at: datetime | None
    active: bool

"""What an API token may do: its scopes, and the scope each request needs.

A token is a credential a script keeps, often on another machine; a stolen one should
open as little as its job needs. Each token carries scopes chosen when it is minted
(``read`` unless more are asked for); a request made with it needs one:

- ``read``: any safe request (GET, HEAD), pages included;
- ``studies``: creating studies, enrolling, withdrawing and deleting participants, the
  guided session's actions;
- ``control``: every rig command (engage, e-stop, k_f, recordings, replay);
- ``jobs``: launching and cancelling training and evaluation jobs;
- ``tokens``: minting and revoking tokens (minting also needs the password).

A write outside these (a page's form) is never done with a token: those are for the
browser's session. Tokens made before scopes existed keep every scope (migration
app0004), as they worked before.
"""

from __future__ import annotations

from collections.abc import Iterable

#: Every scope, with what it allows (shown in the API schema and the docs).
TOKEN_SCOPES: dict[str, str] = {
    "read": "any GET of the API and the pages",
    "studies": "create studies, enroll/withdraw/delete participants, run session actions",
    "control": "rig commands: engage, e-stop, controller and k_f, recordings, replay",
    "jobs": "launch and cancel training and evaluation jobs",
    "tokens": "mint and revoke API tokens (minting also needs the password)",
}

#: Where a token was minted without saying: least privilege.
DEFAULT_SCOPES = ("read",)

#: The scope a write needs, by the start of its path (the first match counts).
_WRITE_SCOPES: tuple[tuple[str, str], ...] = (
    ("/api/control/", "control"),
    ("/api/studies", "studies"),
    ("/api/participants/", "studies"),
    ("/api/jobs", "jobs"),
    ("/api/tokens", "tokens"),
)

SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})


def needed_scope(method: str, path: str) -> str | None:
    """The scope a token needs for ``method path``; None: no token may do it."""
    if method.upper() in SAFE_METHODS:
        return "read"
    for prefix, scope in _WRITE_SCOPES:
        if path.startswith(prefix):
            return scope
    return None


def parse_scopes(text: str) -> frozenset[str]:
    """A token row's scopes (stored space-separated, as OAuth writes them)."""
    return frozenset(text.split())


def format_scopes(scopes: Iterable[str]) -> str:
    """Scopes in ``TOKEN_SCOPES``' order, space-separated, each once."""
    chosen = set(scopes)
    unknown = sorted(chosen - set(TOKEN_SCOPES))
    if unknown:
        raise ValueError(f"unknown token scope(s) {unknown}; known: {list(TOKEN_SCOPES)}")
    return " ".join(s for s in TOKEN_SCOPES if s in chosen)


def refusal(method: str, path: str, scopes: frozenset[str]) -> str | None:
    """Why a token with ``scopes`` may not do ``method path`` (None: it may)."""
    needed = needed_scope(method, path)
    have = ", ".join(s for s in TOKEN_SCOPES if s in scopes) or "none"
    if needed is None:
        return f"an API token cannot {method} {path}: use the web app's login for that"
    if needed not in scopes:
        return (
            f"this token's scopes ({have}) do not allow {method} {path}: it needs "
            f"'{needed}'; mint a token with that scope"
        )
    return None

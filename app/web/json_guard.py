"""Refuse JSON bodies with non-finite numbers before any route or error handler sees them.

Python's ``json`` accepts ``NaN``, ``Infinity`` and ``-Infinity`` (not JSON at all) and
turns an overflowing literal such as ``1e999999`` into ``inf``. FastAPI parses bodies
with it, so such a value reached pydantic, and when pydantic refused it the default
validation handler echoed the value back and ``JSONResponse`` (``allow_nan=False``) failed
on it: every JSON endpoint answered 500. Fields that allow any float or ``Any`` would
have stored the value. One ASGI middleware closes that for every route at once: it
reads a JSON body, and if any number in it is not finite it answers 422 naming the
field (``body.k_f``), without the value. Everything else passes through unchanged.
"""

from __future__ import annotations

import json
import math

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from gelloforce.app.web.asgi_answer import send_json

#: Bodies larger than this are not inspected here (routes bound their own inputs).
MAX_INSPECTED_BYTES = 8 * 1024 * 1024


class _NonFinite:
    """Stands in for ``NaN``/``Infinity`` while parsing, so the walk can find it."""

    def __init__(self, text: str) -> None:
        self.text = text


def _parse_float(text: str) -> float | _NonFinite:
    value = float(text)
    return value if math.isfinite(value) else _NonFinite(text)


def find_non_finite(
    value: object, path: tuple[str | int, ...] = ("body",)
) -> tuple[str | int, ...] | None:
    """The location of the first non-finite number in a parsed body, or None."""
    if isinstance(value, _NonFinite):
        return path
    if isinstance(value, float) and not math.isfinite(value):
        return path
    if isinstance(value, dict):
        for key, item in value.items():
            found = find_non_finite(item, (*path, key))
            if found is not None:
                return found
    elif isinstance(value, list):
        for index, item in enumerate(value):
            found = find_non_finite(item, (*path, index))
            if found is not None:
                return found
    return None


def non_finite_location(body: bytes) -> tuple[str | int, ...] | None:
    """Where ``body`` (JSON) holds ``NaN``, ``Infinity`` or an overflowing number."""
    try:
        parsed = json.loads(body, parse_constant=_NonFinite, parse_float=_parse_float)
    except (ValueError, RecursionError):  # not JSON: FastAPI answers that itself (422/400)
        return None
    return find_non_finite(parsed)


def location_text(loc: tuple[str | int, ...]) -> str:
    return ".".join(str(part) for part in loc)


def _is_json(scope: Scope) -> bool:
    for name, value in scope.get("headers", []):
        if name == b"content-type":
            media = value.split(b";", 1)[0].strip().lower()
            return media == b"application/json" or media.endswith(b"+json")
    return False


class NonFiniteJsonGuard:
    """ASGI middleware: 422 for a JSON body with a non-finite number, else pass through."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or not _is_json(scope):
            await self.app(scope, receive, send)
            return
        chunks: list[bytes] = []
        size = 0
        more = True
        while more:
            message = await receive()
            if message["type"] != "http.request":  # disconnect: let the app see it
                await self.app(scope, _replay([message]), send)
                return
            chunk = message.get("body", b"")
            chunks.append(chunk)
            size += len(chunk)
            more = message.get("more_body", False)
        body = b"".join(chunks)
        loc = non_finite_location(body) if size <= MAX_INSPECTED_BYTES else None
        if loc is not None:
            await _send_422(send, loc)
            return
        await self.app(scope, _replay([{"type": "http.request", "body": body}], receive), send)


def _replay(messages: list[Message], then: Receive | None = None) -> Receive:
    pending = list(messages)

    async def receive() -> Message:
        if pending:
            return pending.pop(0)
        if then is not None:
            return await then()
        return {"type": "http.disconnect"}

    return receive


async def _send_422(send: Send, loc: tuple[str | int, ...]) -> None:
    where = location_text(loc)
    payload = {
        "detail": [
            {
                "type": "finite_number",
                "loc": [str(p) if not isinstance(p, int) else p for p in loc],
                "msg": f"{where}: NaN, Infinity and out-of-range numbers are not allowed",
            }
        ]
    }
    await send_json(send, 422, payload)

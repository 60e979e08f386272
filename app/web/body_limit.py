"""A size limit on every request body, smaller where no login is needed.

Before, nothing bounded a body: an unauthenticated 200 MiB JSON post to ``/api/tlx/...``
was read in full (38 s, the server 309 -> 891 MiB) before its 422. This ASGI middleware
sits outermost: a ``Content-Length`` above the limit is answered 413 before any byte is
read, and a chunked body is counted as it arrives and cut off at the limit. Routes that
anyone may call (login, the participant's TLX form) get :data:`PUBLIC_LIMIT_BYTES`;
the rest :data:`LIMIT_BYTES`, far above any form or JSON command the app takes.
"""

from __future__ import annotations

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from gelloforce.app.web.asgi_answer import send_json

#: Any body (an experimenter's JSON command, a study form): the largest the app takes is
#: a study with its protocol text, a few KiB.
LIMIT_BYTES = 1024 * 1024
#: Bodies on routes without a login: the login form, the participant's TLX form.
PUBLIC_LIMIT_BYTES = 16 * 1024
#: Path prefixes that answer without a login.
PUBLIC_PREFIXES = ("/login", "/tlx/", "/api/tlx/")


def limit_for(path: str) -> int:
    return PUBLIC_LIMIT_BYTES if path.startswith(PUBLIC_PREFIXES) else LIMIT_BYTES


class BodyTooLarge(Exception):
    """Raised into the app when a streamed body passes its limit."""


class BodySizeLimit:
    """ASGI middleware: 413 for a body above its route's limit, never reading past it."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = limit_for(scope.get("path", ""))
        declared = _content_length(scope)
        if declared is not None and declared > limit:
            await _send_413(send, limit)
            return
        received = 0
        started = False

        async def counted() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    raise BodyTooLarge
            return message

        async def tracking_send(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, counted, tracking_send)
        except BodyTooLarge:
            if not started:
                await _send_413(send, limit)


def _content_length(scope: Scope) -> int | None:
    for name, value in scope.get("headers", []):
        if name == b"content-length":
            try:
                return int(value)
            except ValueError:
                return None
    return None


async def _send_413(send: Send, limit: int) -> None:
    detail = f"request body too large: at most {limit // 1024} KiB on this route"
    await send_json(send, 413, {"detail": detail}, ((b"connection", b"close"),))

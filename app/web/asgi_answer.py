"""A JSON answer sent straight from an ASGI middleware (before any route or handler)."""

from __future__ import annotations

import json

from starlette.types import Send


async def send_json(
    send: Send, status: int, payload: object, extra_headers: tuple[tuple[bytes, bytes], ...] = ()
) -> None:
    raw = json.dumps(payload).encode()
    headers = [(b"content-type", b"application/json"), (b"content-length", str(len(raw)).encode())]
    await send(
        {"type": "http.response.start", "status": status, "headers": headers + list(extra_headers)}
    )
    await send({"type": "http.response.body", "body": raw})

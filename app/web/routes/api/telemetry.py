"""``/ws/telemetry``: decimated JSON samples for the operator page's plots.

Each browser gets its own bounded queue from the hub; this coroutine only ever waits on
that queue and on its own socket, so a slow browser delays nobody else.
"""

from __future__ import annotations

import contextlib
import math
import time

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from gelloforce.app.web.security.sessions import SESSION_ID_KEY, session_user

router = APIRouter(tags=["telemetry"])

MAX_RATE_HZ = 100.0


async def _logged_in(websocket: WebSocket) -> bool:
    """A live server-side session (checked in a thread: SQLite may wait on a lock)."""
    import asyncio

    raw = websocket.session.get(SESSION_ID_KEY)
    if not isinstance(raw, str):
        return False

    def lookup() -> bool:
        with websocket.app.state.gf.sessions() as db:
            return session_user(db, raw) is not None

    return await asyncio.to_thread(lookup)


def _same_origin(websocket: WebSocket) -> bool:
    """A browser always sends ``Origin`` on a websocket; a page of another site that
    opens this one with the operator's cookie sends its own. Scripts without a browser
    may send none (they have the cookie or token already)."""
    from urllib.parse import urlsplit

    origin = websocket.headers.get("origin")
    if origin is None:
        return True
    host = websocket.headers.get("host", "")
    return urlsplit(origin).netloc.lower() == host.lower()


@router.websocket("/ws/telemetry")
async def telemetry(websocket: WebSocket, rate_hz: float = 30.0) -> None:
    """Send at most ``rate_hz`` samples per second; a slow socket only fills its own queue."""
    if not _same_origin(websocket):
        await websocket.close(code=1008, reason="cross-origin websocket refused")
        return
    if not await _logged_in(websocket):
        await websocket.close(code=1008, reason="login required")
        return
    if not (math.isfinite(rate_hz) and 0 < rate_hz <= MAX_RATE_HZ):
        await websocket.close(code=1003, reason=f"rate_hz must be in (0, {MAX_RATE_HZ:g}]")
        return
    await websocket.accept()
    hub = websocket.app.state.gf.hub
    client = hub.subscribe()
    period_s = 1.0 / rate_hz
    # Schedule sends on a fixed grid (not "period after the last send"), with a little
    # slack for arrival jitter, so rate_hz equal to the control rate really sends them all.
    slack_s = 0.25 * period_s
    next_send = 0.0
    try:
        while True:
            sample = await client.queue.get()
            now = time.monotonic()
            if now + slack_s < next_send:
                continue
            next_send = max(next_send + period_s, now)
            # The fields the plots and the status bar use (Telemetry.PLOT_FIELDS).
            await websocket.send_json({**sample.plot_view(), "dropped": client.dropped})
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        hub.unsubscribe(client)
        with contextlib.suppress(Exception):
            await websocket.close()

"""A deadline for a request's headers: a client that dribbles them is closed (slowloris).

uvicorn closes an idle keep-alive connection after ``timeout_keep_alive``, but any byte
cancels that timer, and nothing bounds how long the request line and headers may take:
one byte every few seconds held a connection open indefinitely (issue 28). This
protocol is uvicorn's h11 protocol with one timer more. It is armed when a connection
opens and after each response, disarmed once a request's headers are complete (h11 has
started a request cycle) or the connection became a websocket, and when it fires on a
connection still waiting for headers, the connection is closed. Bodies are not timed
here (the body-size limit bounds them, ``app/web/body_limit.py``).
"""

from __future__ import annotations

import asyncio
import logging
from typing import Any

from uvicorn.protocols.http.h11_impl import H11Protocol

log = logging.getLogger(__name__)


class HeaderTimeoutH11Protocol(H11Protocol):
    """uvicorn's h11 protocol, closing connections whose headers take too long."""

    #: Set per server by :func:`protocol_with_header_timeout`.
    header_timeout_s: float = 10.0

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._header_timer: asyncio.TimerHandle | None = None

    def _arm_header_timer(self) -> None:
        self._disarm_header_timer()
        self._header_timer = self.loop.call_later(self.header_timeout_s, self._headers_too_slow)

    def _disarm_header_timer(self) -> None:
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None

    def _waiting_for_headers(self) -> bool:
        return self.cycle is None or self.cycle.response_complete

    def _headers_too_slow(self) -> None:
        self._header_timer = None
        if self.transport.is_closing() or not self._waiting_for_headers():
            return
        client = f"{self.client[0]}:{self.client[1]}" if self.client else "a client"
        log.warning(
            "closed the connection of %s: no complete request headers within %g s",
            client,
            self.header_timeout_s,
        )
        self.transport.close()

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._arm_header_timer()

    def handle_events(self) -> None:
        super().handle_events()
        upgraded = self.transport.get_protocol() is not self
        if upgraded or not self._waiting_for_headers():
            self._disarm_header_timer()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        if not self.transport.is_closing():
            self._arm_header_timer()

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm_header_timer()
        super().connection_lost(exc)


def protocol_with_header_timeout(seconds: float) -> type[HeaderTimeoutH11Protocol]:
    """The protocol class uvicorn instantiates per connection, with ``seconds`` set."""
    return type(
        "HeaderTimeoutH11Protocol", (HeaderTimeoutH11Protocol,), {"header_timeout_s": seconds}
    )

"""Only logged-in users reach the 3D view: a pass per login session, checked by Viser.

Viser serves its own page and websocket on its own port and has no login, so anyone
who could reach that port could drag ``/operator_hand`` and move an engaged follower
(issue 28, item 2: 0.46 rad during a participant's trial). The web app therefore hands
the operator page's iframe a *pass*, a random string bound to the viewer's login
session, inside the websocket URL that Viser's client opens (its ``?websocket=`` URL
parameter, see :func:`viewer_url`). The gate installed on the Viser server then

- reads the pass from the websocket request's path when a client connects and closes
  the connection (code 1008) unless the pass names a live session;
- drops every message of a client that was not admitted, before Viser applies it, so
  not even the handle's shared pose moves (messages a refused client sent before the
  close still arrive, which is why closing alone is not enough);
- checks the session again (at most once a second per pass), so a logout or an
  expired session ends the client's control within a second and closes it.

Viser 1.1 has no public hook for the request or for incoming messages, so the gate
uses two private attributes of its websocket server (``_live_connections`` and
``_handle_incoming_message``). :meth:`LoginGate.install` checks that both exist and
refuses to start the view otherwise: a viser upgrade that renames them leaves the app
without a 3D view (logged), never with an open one.
"""

from __future__ import annotations

import asyncio
import logging
import secrets
import threading
import time
from collections import OrderedDict
from collections.abc import Awaitable, Callable
from typing import Protocol
from urllib.parse import quote

log = logging.getLogger(__name__)

#: Path prefix of the websocket URL that carries a pass: ``ws://host:port/pass/<pass>``.
PASS_PATH = "/pass/"
#: Websocket close code for a client without a live login (RFC 6455: policy violation).
CLOSE_POLICY = 1008
CLOSE_REASON = "log in to the gelloforce web app: the 3D view opens from its operator page"
#: How long a session's liveness is trusted before the database is asked again.
RECHECK_S = 1.0
#: Passes remembered at most; the oldest is forgotten first (its page must reload).
MAX_PASSES = 1024


#: How viser 1.1 dispatches a client's message (``WebsockMessageHandler``); the message
#: itself is only passed on or dropped here.
Dispatch = Callable[[int, object], Awaitable[None]]


class _Connection(Protocol):
    """A live websocket of viser's server (``websockets``' ``ServerConnection``)."""

    async def close(self, code: int, reason: str) -> None: ...


class _ViserClient(Protocol):
    """The parts of viser's ``WebsockClientConnection`` that the gate uses."""

    client_id: int
    _handle_incoming_message: Dispatch


class _WebsockServer(Protocol):
    """The parts of viser's ``WebsockServer`` that the gate uses (two of them private,
    checked by :meth:`LoginGate.install`)."""

    _live_connections: dict[int, _Connection]
    _handle_incoming_message: Dispatch

    def on_client_connect(self, cb: Callable[[_ViserClient], Awaitable[None]]) -> None: ...

    def on_client_disconnect(self, cb: Callable[[_ViserClient], None]) -> None: ...


class ViewerPasses:
    """Passes to the 3D view, each bound to one login session (its id hash).

    ``is_live(session_hash)`` says whether that session may still act (not logged out,
    not expired); its answer is cached for :data:`RECHECK_S` per pass.
    """

    def __init__(
        self,
        is_live: Callable[[str], bool],
        recheck_s: float = RECHECK_S,
        max_passes: int = MAX_PASSES,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._is_live = is_live
        self._recheck_s = recheck_s
        self._max = max_passes
        self._clock = clock
        self._session_of: OrderedDict[str, str] = OrderedDict()
        self._checked: dict[str, tuple[float, bool]] = {}
        self._lock = threading.Lock()

    def issue(self, session_hash: str) -> str:
        """A new pass for the session ``session_hash``."""
        token = secrets.token_urlsafe(24)
        with self._lock:
            self._session_of[token] = session_hash
            while len(self._session_of) > self._max:
                old, _ = self._session_of.popitem(last=False)
                self._checked.pop(old, None)
        return token

    def known(self, token: str | None) -> bool | None:
        """The answer of :meth:`admits` without asking the database: None when it is
        due to be asked (so a caller on an event loop can do that on a thread)."""
        if not token:
            return False
        with self._lock:
            if token not in self._session_of:
                return False
            checked = self._checked.get(token)
        if checked is not None and self._clock() - checked[0] < self._recheck_s:
            return checked[1]
        return None

    def admits(self, token: str | None) -> bool:
        """Whether ``token`` is a pass of a session that is live now."""
        known = self.known(token)
        if known is not None:
            return known
        assert token is not None
        now = self._clock()
        with self._lock:
            session = self._session_of.get(token)
        if session is None:
            return False
        try:
            live = bool(self._is_live(session))
        except Exception:  # the database is unreachable: nobody acts from the 3D view
            log.exception("could not check a 3D-view login; refusing it")
            live = False
        with self._lock:
            self._checked[token] = (now, live)
            if not live:
                self._session_of.pop(token, None)  # a dead session never comes back
        return live


def pass_from_path(path: str) -> str | None:
    """The pass in a websocket request path (``/pass/<pass>``, any query ignored)."""
    path = path.partition("?")[0]
    if not path.startswith(PASS_PATH):
        return None
    token = path[len(PASS_PATH) :].strip("/")
    return token or None


def viewer_url(host: str, port: int, token: str | None) -> str:
    """The iframe's URL: Viser's page, told to open its websocket with the pass in it."""
    base = f"http://{host}:{port}/"
    if token is None:
        return base
    return f"{base}?websocket={quote(f'ws://{host}:{port}{PASS_PATH}{token}', safe='')}"


class LoginGate:
    """Admits Viser clients that present a live pass and silences every other."""

    def __init__(self, passes: ViewerPasses) -> None:
        self.passes = passes
        self._pass_of: dict[int, str] = {}
        self.refused_connections = 0
        self.dropped_messages = 0
        self._ws: _WebsockServer | None = None

    def install(self, viser_server: object) -> None:
        """Hook into ``viser_server`` (a ``viser.ViserServer``) before any client connects."""
        ws = getattr(viser_server, "_websock_server", None)
        if (
            ws is None
            or not isinstance(getattr(ws, "_live_connections", None), dict)
            or not callable(getattr(ws, "_handle_incoming_message", None))
        ):
            raise RuntimeError(
                "this viser version hides the websocket request or its message dispatch; "
                "the 3D view cannot check logins, so it is not started (pin viser 1.1)"
            )
        self._ws = ws
        dispatch: Dispatch = ws._handle_incoming_message

        async def gated(client_id: int, message: object) -> None:
            if await self._allowed(client_id):
                await dispatch(client_id, message)

        ws._handle_incoming_message = gated  # looked up per message by viser's consumer
        ws.on_client_connect(self._on_connect)  # awaited before the client's consumer starts
        ws.on_client_disconnect(self._on_disconnect)

    def _connection(self, client_id: int) -> _Connection | None:
        """The websocket of ``client_id`` (None once it is gone)."""
        return None if self._ws is None else self._ws._live_connections.get(client_id)

    async def _on_connect(self, client: _ViserClient) -> None:
        connection = self._connection(client.client_id)
        request = getattr(connection, "request", None)
        token = pass_from_path(getattr(request, "path", "") or "")
        if token is not None and await asyncio.to_thread(self.passes.admits, token):
            self._pass_of[client.client_id] = token
            return
        self.refused_connections += 1
        log.warning("3D view: refused a client without a live login (id %s)", client.client_id)

        async def drop(client_id: int, message: object) -> None:  # its own handlers, too
            self.dropped_messages += 1

        client._handle_incoming_message = drop
        if connection is not None:
            await connection.close(CLOSE_POLICY, CLOSE_REASON)

    def _on_disconnect(self, client: _ViserClient) -> None:
        self._pass_of.pop(client.client_id, None)

    async def _allowed(self, client_id: int) -> bool:
        token = self._pass_of.get(client_id)
        # The cached answer needs no await, so a client's messages keep their order.
        live = self.passes.known(token)
        if live is None:
            live = await asyncio.to_thread(self.passes.admits, token)
        if live:
            return True
        self.dropped_messages += 1
        if token is not None:  # the login ended: this client's control ends with it
            self._pass_of.pop(client_id, None)
            log.warning("3D view: a client's login ended; closing it (id %s)", client_id)
            connection = self._connection(client_id)
            if connection is not None:
                await connection.close(CLOSE_POLICY, CLOSE_REASON)
        return False

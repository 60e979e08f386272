"""Issue 28 item 2: only a logged-in browser moves the rig from the 3D view.

A raw websocket client of Viser's port (as the attacker used) is refused and its drag
moves nothing; the operator page's iframe carries a pass that admits its client; a
logout ends that client's control and closes it. The Viser server, its websocket and
the web app's login are all real; only the rig's ``call`` is replaced by a recorder,
because no control process runs here and the question is what reaches it.
"""

from __future__ import annotations

import contextlib
import html
import re
import time
from collections.abc import Iterator
from urllib.parse import parse_qs, urlsplit

import msgspec
import numpy as np
import pytest
import viser
from fastapi.testclient import TestClient
from viser import _messages
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

from gelloforce.app.web.viewer import start_viewer
from gelloforce.app.web.viewer.login_gate import CLOSE_POLICY
from gelloforce.control import messages as msg
from tests.app.browser_support import free_port
from tests.waiting import wait_for

HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
FAR = (0.25, 0.45, 1.45)  # where the attacker drags the hand: far from home


@pytest.fixture
def rig_view(authed: TestClient, monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple]:
    """The app's viewer on a free port, with a recorder in place of the rig's call."""
    state = authed.app.state.gf
    targets: list[list[float]] = []

    def call(command: object) -> object:
        if isinstance(command, msg.SetHandTarget):
            targets.append(list(command.q_rad))
        raise ConnectionError("no control process in this test")

    monkeypatch.setattr(state.rig, "call", call)
    viewer = start_viewer(state, state.settings.model_copy(update={"viser_port": free_port()}))
    assert viewer is not None
    state.viewer = viewer
    try:
        yield authed, viewer, targets
    finally:
        state.viewer = None
        viewer.stop()


def _open(url: str) -> ClientConnection:
    return connect(url, subprotocols=[f"viser-v{viser.__version__}"], open_timeout=10)


def _drag(ws: ClientConnection, position: tuple[float, float, float], wxyz: tuple) -> None:
    message = _messages.TransformControlsUpdateMessage(
        name="/operator_hand", wxyz=wxyz, position=position
    )
    ws.send(msgspec.msgpack.encode(message.as_serializable_dict()))


def _try_drag(ws: ClientConnection, position: tuple[float, float, float], wxyz: tuple) -> None:
    """An attacker's drag: the server may have closed the connection already."""
    with contextlib.suppress(ConnectionClosed):
        _drag(ws, position, wxyz)


def _closed_code(ws: ClientConnection, seconds: float = 10.0) -> int | None:
    """Read until the server closes; its close code (None: still open at the deadline)."""
    deadline = time.monotonic() + seconds
    try:
        while time.monotonic() < deadline:
            try:
                ws.recv(timeout=0.5)
            except TimeoutError:
                continue
    except ConnectionClosed as exc:
        return exc.rcvd.code if exc.rcvd is not None else None
    return None


def _iframe_websocket(client: TestClient) -> tuple[str, str]:
    src = html.unescape(re.search(r'id="viser" src="([^"]+)"', client.get("/operator").text)[1])
    return src, parse_qs(urlsplit(src).query)["websocket"][0]


def _home_pose(viewer) -> tuple[tuple, tuple]:
    return tuple(map(float, viewer._handle.position)), tuple(map(float, viewer._handle.wxyz))


def _drag_until_sent(ws: ClientConnection, viewer, targets: list) -> None:
    position, wxyz = _home_pose(viewer)
    wait_for(lambda: (_drag(ws, position, wxyz), bool(targets))[1], 15.0, "a drag reached the rig")


def test_an_anonymous_viser_client_is_refused_and_moves_nothing(rig_view) -> None:
    client, viewer, targets = rig_view
    _, wxyz = _home_pose(viewer)
    anonymous = _open(f"ws://127.0.0.1:{viewer.port}/")
    _try_drag(anonymous, FAR, wxyz)  # sent at once, before the server could refuse it
    assert _closed_code(anonymous) == CLOSE_POLICY

    # Control: the operator page's own client is admitted and its drag arrives.
    src, ws_url = _iframe_websocket(client)
    assert src.startswith(f"http://testserver:{viewer.port}/?websocket=")
    with _open(ws_url.replace("testserver", "127.0.0.1")) as admitted:
        _drag_until_sent(admitted, viewer, targets)
    # Every target the rig got is the admitted client's (home), none the attacker's.
    assert all(np.abs(np.array(q) - HOME).max() < 0.05 for q in targets), targets
    assert viewer.gate.refused_connections >= 1


def test_a_made_up_or_reused_pass_is_refused(rig_view) -> None:
    client, viewer, _ = rig_view
    forged = _open(f"ws://127.0.0.1:{viewer.port}/pass/not-a-pass")
    assert _closed_code(forged) == CLOSE_POLICY
    anonymous = TestClient(client.app)  # no login: the page sends it to the login form
    assert anonymous.get("/operator", follow_redirects=False).status_code in (302, 303, 401)


def test_a_logout_ends_the_clients_control_and_closes_it(rig_view) -> None:
    client, viewer, targets = rig_view
    _, ws_url = _iframe_websocket(client)
    ws_url = ws_url.replace("testserver", "127.0.0.1")
    admitted = _open(ws_url)
    _drag_until_sent(admitted, viewer, targets)

    assert client.post("/logout", follow_redirects=False).status_code == 303
    position, wxyz = _home_pose(viewer)

    def closed() -> bool:
        try:
            _drag(admitted, position, wxyz)
            admitted.recv(timeout=0.2)
        except TimeoutError:
            return False
        except ConnectionClosed as exc:
            return exc.rcvd is not None and exc.rcvd.code == CLOSE_POLICY
        return False

    wait_for(closed, 15.0, "the logged-out client was closed")
    sent = len(targets)
    # The same pass opens nothing now, and nothing more reached the rig.
    again = _open(ws_url)
    _try_drag(again, FAR, wxyz)
    assert _closed_code(again) == CLOSE_POLICY
    with _open(f"ws://127.0.0.1:{viewer.port}/") as probe:
        assert _closed_code(probe) == CLOSE_POLICY  # processed after `again`'s drag
    assert len(targets) == sent


def test_passes_recheck_the_session_forget_the_oldest_and_refuse_when_unsure() -> None:
    from gelloforce.app.web.viewer.login_gate import ViewerPasses, pass_from_path

    live = {"s1": True, "s2": True}
    now = [0.0]
    asked: list[str] = []

    def is_live(session: str) -> bool:
        asked.append(session)
        if session == "broken":
            raise OSError("database is locked")
        return live[session]

    passes = ViewerPasses(is_live, recheck_s=1.0, max_passes=2, clock=lambda: now[0])
    p1 = passes.issue("s1")
    assert passes.admits(p1) and passes.admits(p1) and asked == ["s1"]  # cached for 1 s
    live["s1"] = False
    assert passes.admits(p1)  # still within the second
    now[0] = 1.5
    assert not passes.admits(p1) and not passes.admits(p1)  # dead sessions stay dead
    p2, p3 = passes.issue("s2"), passes.issue("s2")
    p4 = passes.issue("s2")  # the oldest of three is forgotten
    assert not passes.admits(p2) and passes.admits(p3) and passes.admits(p4)
    assert not passes.admits(passes.issue("broken"))  # cannot ask: refused, not admitted
    assert not passes.admits(None) and not passes.admits("") and not passes.admits("x")
    assert pass_from_path("/pass/abc?x=1") == "abc" and pass_from_path("/abc") is None
    assert pass_from_path("/pass/") is None


def test_a_viser_without_the_hooks_the_gate_needs_is_not_started() -> None:
    from gelloforce.app.web.viewer.login_gate import LoginGate, ViewerPasses

    class OtherViser:
        _websock_server = object()  # neither the connections nor the dispatch

    with pytest.raises(RuntimeError, match="cannot check logins"):
        LoginGate(ViewerPasses(lambda s: True)).install(OtherViser())

"""Issue 12, F9: the command socket admits only the key holder, confines episodes, enforces limits."""

from __future__ import annotations

import math
import os
import stat
import time

import pytest
import zmq

from gelloforce.control.ipc import (
    CommandServer,
    ControlClient,
    ControlEndpoints,
    ControlError,
    ControlTimeout,
)
from gelloforce.control.ipc_auth import ControlKeyError, ensure_keys, load_keys
from gelloforce.control.messages import Disengage, Engagement, Shutdown

from .conftest import free_port, spawn_control


def _server(tmp_path, **kwargs):
    endpoint = f"tcp://127.0.0.1:{free_port()}"
    keys_dir = str(tmp_path / "keys")
    server = CommandServer(
        endpoint, lambda c: Engagement(engaged=False), keys_dir=keys_dir, **kwargs
    )
    server.start()
    return server, ControlEndpoints(command=endpoint, keys_dir=keys_dir)


def test_f9_command_socket_refuses_clients_without_the_key(tmp_path):
    server, ep = _server(tmp_path)
    try:
        assert ControlClient(ep, timeout_s=2).request(Disengage()) == Engagement(engaged=False)
        # Anyone else on the machine: no keys at all (the old, open socket) ...
        with pytest.raises(ControlTimeout):
            ControlClient(ControlEndpoints(command=ep.command), timeout_s=0.5).request(Shutdown())
        # ... or a well-formed CURVE client with its own key pair and the public server key.
        keys = load_keys(ep.keys_dir)
        public, secret = zmq.curve_keypair()
        sock = zmq.Context.instance().socket(zmq.REQ)
        sock.setsockopt(zmq.LINGER, 0)
        # The server rejects the handshake: if it does so before the request is queued,
        # the REQ socket has no connection to queue it on and send would wait forever
        # (a race a slower machine loses); not even being able to send is a refusal too.
        sock.setsockopt(zmq.SNDTIMEO, 2000)
        sock.curve_serverkey, sock.curve_publickey, sock.curve_secretkey = (
            keys.server_public,
            public,
            secret,
        )
        sock.connect(ep.command)
        try:
            sock.send(b"\x81\xa7command\xa6engage")
        except zmq.Again:
            pass  # no connection survived the handshake: refused
        else:
            assert not sock.poll(500), "an unknown client key got an answer"
        sock.close(0)
    finally:
        server.stop()


def test_f9_keys_are_private_and_a_readable_key_dir_is_refused(tmp_path):
    keys_dir = tmp_path / "keys"
    first = ensure_keys(keys_dir)
    assert stat.S_IMODE(keys_dir.stat().st_mode) == 0o700
    for path in keys_dir.iterdir():
        assert stat.S_IMODE(path.stat().st_mode) == 0o600, path
    assert ensure_keys(keys_dir) == first  # kept across restarts
    os.chmod(keys_dir / "client.secret", 0o644)
    with pytest.raises(ControlKeyError, match="client.secret.*other users"):
        load_keys(keys_dir)
    with pytest.raises(ControlKeyError, match="no control keys"):
        load_keys(tmp_path / "missing")


def test_f9_command_rate_is_limited_in_the_server(tmp_path):
    server, ep = _server(tmp_path, max_rate_hz=20.0, burst=5)
    try:
        client = ControlClient(ep, timeout_s=2)
        refused = 0
        for _ in range(30):
            try:
                client.request(Disengage())
            except ControlError as exc:
                assert "too many commands" in str(exc)
                refused += 1
        assert refused >= 15
        time.sleep(0.3)
        assert client.request(Disengage()) == Engagement(engaged=False)
    finally:
        server.stop()


def test_f9_control_process_confines_episodes_and_enforces_k_f(tmp_path):
    data = tmp_path / "data"
    outside = tmp_path / "outside"
    outside.mkdir()
    proc, ep = spawn_control("--data-dir", str(data))
    try:
        keys_dir = data / "control_keys"
        assert stat.S_IMODE(keys_dir.stat().st_mode) == 0o700
        assert stat.S_IMODE((keys_dir / "client.secret").stat().st_mode) == 0o600
        with pytest.raises(ControlTimeout):
            ControlClient(ControlEndpoints(command=ep.command), timeout_s=0.5).status()

        client = ControlClient(ep, timeout_s=3.0)
        for where in (str(outside), "/etc", str(data / ".." / "outside"), "../x", "~"):
            with pytest.raises(ControlError, match="inside the data directory"):
                client.start_episode(where, {})
        (data / "link").symlink_to(outside)
        with pytest.raises(ControlError, match="inside the data directory"):
            client.start_episode(str(data / "link" / "eps"), {})
        path = client.start_episode(str(data / "episodes" / "ok"), {}).path
        assert path.startswith(str(data.resolve()))
        client.discard_episode()

        for k_f in (0.5, math.nan, math.inf, -0.01):
            with pytest.raises(ControlError, match="k_f"):
                client.set_kf(k_f)
        assert client.status().k_f <= client.status().k_f_max
        with pytest.raises(ControlError, match="gripper must be a finite"):
            client.set_hand_target([0.0] * 7, math.nan)
        with pytest.raises(ControlError, match="7 finite"):
            client.set_hand_target([math.inf] * 7, 0.5)
    finally:
        proc.kill()
        proc.wait()

"""The IPC layer: msgpack only, validated requests, every failure answered."""

import numpy as np
import pytest

from gelloforce.control.ipc import (
    COMMANDS,
    CommandServer,
    ControlClient,
    ControlEndpoints,
    ControlError,
    pack,
    unpack,
    validate_request,
)


def test_numpy_round_trips_as_plain_lists_and_pickle_is_never_used():
    data = pack({"q": np.arange(3.0), "n": np.int64(4), "nested": {"a": (1, 2)}})
    assert b"numpy" not in data and b"\x80\x04" not in data  # no pickle opcodes
    assert unpack(data) == {"q": [0.0, 1.0, 2.0], "n": 4, "nested": {"a": [1, 2]}}
    with pytest.raises(ValueError):
        unpack(pack([1, 2]))  # type: ignore[arg-type]


def test_requests_are_validated():
    assert validate_request({"command": "set_kf", "args": {"k_f": 0.1}}) == ("set_kf", {"k_f": 0.1})
    with pytest.raises(ValueError, match="needs argument"):
        validate_request({"command": "set_kf"})
    with pytest.raises(ValueError, match="unknown command"):
        validate_request({"command": "__import__"})
    assert "engage" in COMMANDS


def test_server_answers_errors_and_garbage_without_dying(tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    endpoint = f"tcp://127.0.0.1:{port}"

    def handler(command, args):
        if command == "engage":
            raise RuntimeError("leader and follower are not aligned")
        return {"echo": command}

    server = CommandServer(endpoint, handler)
    server.start()
    try:
        client = ControlClient(ControlEndpoints(command=endpoint), timeout_s=2)
        assert client.status() == {"echo": "status"}
        with pytest.raises(ControlError, match="not aligned"):
            client.engage()
        import zmq

        raw = zmq.Context.instance().socket(zmq.REQ)
        raw.connect(endpoint)
        raw.send(b"\xc1 not msgpack")
        assert raw.poll(2000)
        assert unpack(raw.recv())["ok"] is False
        raw.close(0)
        assert client.status() == {"echo": "status"}  # still serving
    finally:
        server.stop()

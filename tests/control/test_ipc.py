"""The IPC layer: msgpack only, validated requests, every failure answered."""

import numpy as np
import pytest

from gelloforce.control.ipc import (
    CommandServer,
    ControlClient,
    ControlEndpoints,
    ControlError,
    pack,
    unpack,
)
from gelloforce.control.messages import Disengage, Engagement, MessageError, SetKf, Status


def test_numpy_round_trips_as_plain_lists_and_pickle_is_never_used():
    data = pack({"q": np.arange(3.0), "n": np.int64(4), "nested": {"a": (1, 2)}})
    assert b"numpy" not in data and b"\x80\x04" not in data  # no pickle opcodes
    assert unpack(data) == {"q": [0.0, 1.0, 2.0], "n": 4, "nested": {"a": [1, 2]}}
    with pytest.raises(ValueError):
        unpack(pack([1, 2]))  # type: ignore[arg-type]


def test_server_answers_errors_and_garbage_without_dying(tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    endpoint = f"tcp://127.0.0.1:{port}"

    def handler(command):
        if command.command == "engage":
            raise RuntimeError("leader and follower are not aligned")
        return Engagement(engaged=False)  # not what set_kf answers: the client says so

    server = CommandServer(endpoint, handler)
    server.start()
    try:
        client = ControlClient(ControlEndpoints(command=endpoint), timeout_s=2)
        reply = client.request(Disengage())
        assert reply == Engagement(engaged=False) and reply.engaged is False  # typed
        with pytest.raises(
            MessageError, match=r"reply to 'set_kf': unknown field\(s\) \['engaged'\]"
        ):
            client.request(SetKf(k_f=0.01))
        with pytest.raises(ControlError, match="not aligned"):
            client.engage()
        import zmq

        raw = zmq.Context.instance().socket(zmq.REQ)
        raw.connect(endpoint)
        raw.send(b"\xc1 not msgpack")
        assert raw.poll(2000)
        assert unpack(raw.recv())["ok"] is False
        raw.send(pack({"command": "set_kf", "args": {"k_f": "high"}}))
        assert raw.poll(2000)
        reply = unpack(raw.recv())
        assert reply == {"ok": False, "error": "set_kf.k_f must be a number, got 'high'"}
        raw.close(0)
        assert client.disengage() == Engagement(engaged=False)  # still serving
    finally:
        server.stop()


def test_a_command_that_may_take_long_declares_it_once_for_both_sides(rig):
    """Issue 29: finishing an episode may take longer than a status poll; StopEpisode
    declares how long, the control process waits for the loop that long and its clients
    wait for the reply that long (plus the way back). A loop that does not get to it in
    time is reported as a timeout naming the command, not as ``Empty``."""
    from gelloforce.control.ipc import REPLY_MARGIN_S
    from gelloforce.control.messages import (
        DEFAULT_COMMAND_TIMEOUT_S,
        Recover,
        StartEpisode,
        StopEpisode,
        command_timeout_s,
    )

    from .conftest import make_loop

    client = ControlClient(ControlEndpoints(command="tcp://127.0.0.1:1"), timeout_s=1.0)
    assert command_timeout_s(Status()) == DEFAULT_COMMAND_TIMEOUT_S
    assert client.reply_timeout_s(Status()) == 1.0  # a quick poll stays quick
    stop_s = command_timeout_s(StopEpisode)
    assert client.reply_timeout_s(StopEpisode()) == stop_s + REPLY_MARGIN_S
    # A command without a time of its own gets what the control process gives the loop
    # (StartEpisode waits for the file to open): the client never gives up first.
    start = StartEpisode(out_dir="episodes", metadata={})
    assert client.reply_timeout_s(start) == DEFAULT_COMMAND_TIMEOUT_S + REPLY_MARGIN_S
    assert command_timeout_s(Recover) > stop_s > DEFAULT_COMMAND_TIMEOUT_S

    loop = make_loop(rig)  # nobody ticks it: the command is never applied
    with pytest.raises(TimeoutError, match="did not carry out 'stop_episode' within 0.05 s"):
        loop.submit(lambda: None, 0.05, "'stop_episode'")
    loop.tick()  # the late command runs at the next tick boundary, harmlessly


def _endpoint() -> str:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp://127.0.0.1:{s.getsockname()[1]}"


def test_an_estop_is_answered_while_a_slow_command_is_still_being_carried_out():
    """Finishing an episode may take up to StopEpisode.timeout_s (10 s) on a slow disk,
    a robot's error recovery up to 30 s: an e-stop sent meanwhile, from a client of its
    own, is carried out at once, not queued behind it. The slow command still gets its
    reply, and commands that are not urgent keep their order."""
    import threading

    from gelloforce.control.messages import (
        Engage,
        EpisodeWritten,
        Estop,
        EstopLatch,
        StopEpisode,
    )

    endpoint = _endpoint()
    writing, written = threading.Event(), threading.Event()
    carried_out: list[str] = []

    def handler(command):
        carried_out.append(command.command)
        if isinstance(command, StopEpisode):
            writing.set()
            assert written.wait(20), "the test never let the episode finish"
            return EpisodeWritten(path="episode_0.hdf5", steps=10, dropped=0)
        if isinstance(command, Estop):
            return EstopLatch(estop=True)
        return Engagement(engaged=False)

    server = CommandServer(endpoint, handler)
    server.start()
    replies: dict[str, object] = {}
    recorder = ControlClient(ControlEndpoints(command=endpoint), timeout_s=2)
    console = ControlClient(ControlEndpoints(command=endpoint), timeout_s=2)
    other = ControlClient(ControlEndpoints(command=endpoint), timeout_s=30)
    try:
        stopping = threading.Thread(
            target=lambda: replies.update(stop=recorder.request(StopEpisode(success=True)))
        )
        stopping.start()
        assert writing.wait(10)
        queued = threading.Thread(target=lambda: replies.update(engage=other.request(Engage())))
        queued.start()
        # The e-stop: answered while the episode is still being written.
        assert console.request(Estop()) == EstopLatch(estop=True)
        assert "stop" not in replies and stopping.is_alive()
        assert carried_out == ["stop_episode", "estop"]  # engage waits its turn
        written.set()
        stopping.join(10)
        queued.join(10)
        assert replies["stop"] == EpisodeWritten(path="episode_0.hdf5", steps=10, dropped=0)
        assert replies["engage"] == Engagement(engaged=False)
        assert carried_out == ["stop_episode", "estop", "engage"]
    finally:
        written.set()
        for client in (recorder, console, other):
            client.close()
        server.stop()


def test_a_reply_finished_as_the_server_stops_still_reaches_its_client():
    """Shutdown's reply is finished on the worker while the process is already stopping
    the server (the loop sees the stop flag at its next tick): it is sent, not lost."""
    import threading

    from gelloforce.control.messages import Shutdown, Stopping

    endpoint = _endpoint()
    server = CommandServer(endpoint, lambda command: Stopping(stopping=True))

    def handler(command):
        threading.Thread(target=server.stop).start()  # as the control process does
        return Stopping(stopping=True)

    server.handler = handler
    server.start()
    client = ControlClient(ControlEndpoints(command=endpoint), timeout_s=3)
    try:
        assert client.request(Shutdown()) == Stopping(stopping=True)
    finally:
        client.close()


def test_an_idle_server_sleeps_and_a_worker_reply_wakes_it_at_once():
    """The socket's thread shares the control process's GIL with the loop: idle, it
    must not wake on a short timer (it woke every 10 ms), and a reply the worker
    finishes must still leave at once, not at the next idle timeout."""
    import time

    from gelloforce.control.messages import Engage

    endpoint = _endpoint()
    server = CommandServer(endpoint, lambda command: Engagement(engaged=False))
    server.start()
    # A timeout shorter than the idle poll: a reply that waited for it would time out.
    client = ControlClient(ControlEndpoints(command=endpoint), timeout_s=0.9)
    try:
        for _ in range(10):  # engage is not urgent: the worker answers it
            assert client.request(Engage()) == Engagement(engaged=False)
        before = server.wakeups
        time.sleep(1.5)  # idle: at most the idle polls' wake-ups, not 150
        assert server.wakeups - before <= 3
    finally:
        client.close()
        server.stop()
    assert not server._thread.is_alive()  # stop woke it, without waiting for a timeout

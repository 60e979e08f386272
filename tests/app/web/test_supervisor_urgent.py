"""The web app's e-stop does not queue behind its own slow request: the supervisor sends
urgent commands (Command.urgent) over a client of their own (app/web/supervisor.py),
and the control process's server carries them out at once (control/ipc.py)."""

from __future__ import annotations

import threading
from pathlib import Path

from gelloforce.app.web.supervisor import ControlSupervisor, SupervisorConfig
from gelloforce.control.ipc import CommandServer, ControlClient, ControlEndpoints
from gelloforce.control.messages import (
    Engagement,
    EpisodeWritten,
    Estop,
    EstopLatch,
    Status,
    StopEpisode,
)
from tests.app.browser_support import free_port


def test_an_estop_from_the_web_is_carried_out_while_its_episode_is_being_written(
    tmp_path: Path,
) -> None:
    endpoint = f"tcp://127.0.0.1:{free_port()}"
    writing, written = threading.Event(), threading.Event()

    def handler(command):
        if isinstance(command, StopEpisode):
            writing.set()
            assert written.wait(20), "the test never let the episode finish"
            return EpisodeWritten(path="episode_0.hdf5", steps=10, dropped=0)
        if isinstance(command, Estop):
            return EstopLatch(estop=True)
        return Engagement(engaged=False)

    server = CommandServer(endpoint, handler)
    server.start()
    made: list[ControlClient] = []

    def client() -> ControlClient:
        made.append(ControlClient(ControlEndpoints(command=endpoint), timeout_s=2.0))
        return made[-1]

    web = ControlSupervisor(
        SupervisorConfig(endpoint, f"tcp://127.0.0.1:{free_port()}", tmp_path), client
    )
    # Its control process is this test's server: the supervisor is told it is serving,
    # as it tells itself once its child answers (no child is started here).
    web._state = "ready"
    replies: dict[str, object] = {}
    try:
        stopping = threading.Thread(
            target=lambda: replies.update(stop=web.call(StopEpisode(success=True)))
        )
        stopping.start()
        assert writing.wait(10)
        assert web.call(Estop()) == EstopLatch(estop=True)  # not behind the stop
        assert stopping.is_alive() and "stop" not in replies
        assert Status.urgent and not StopEpisode.urgent
        assert len(made) == 2  # one client for urgent commands, one for the rest
        written.set()
        stopping.join(10)
        assert replies["stop"] == EpisodeWritten(path="episode_0.hdf5", steps=10, dropped=0)
    finally:
        written.set()
        web._close_clients()
        server.stop()

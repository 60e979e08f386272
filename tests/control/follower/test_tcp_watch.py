"""The FR3 adapter's check that the robot's TCP connection is still open.

It runs on every tick of the loop, so after it has found the connection once it must
not scan /proc/net/tcp again (2.7 ms on this machine: the whole kernel hash table);
it asks the kernel about that one socket (netlink sock_diag).
"""

from __future__ import annotations

import os
import socket
import time

import pytest

from gelloforce.control.follower import tcp_watch
from gelloforce.control.follower.tcp_watch import ConnectionWatch


def _connected_pair(family: int, host: str) -> tuple[socket.socket, socket.socket, int]:
    server = socket.socket(family)
    server.bind((host, 0))
    server.listen(1)
    port = server.getsockname()[1]
    client = socket.create_connection((host, port))
    accepted, _ = server.accept()
    server.close()
    return client, accepted, port


def _wait_closed(watch: ConnectionWatch, timeout_s: float = 2.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if watch.closed():
            return True
        time.sleep(0.005)
    return False


@pytest.mark.parametrize(
    ("family", "host"), [(socket.AF_INET, "127.0.0.1"), (socket.AF_INET6, "::1")]
)
def test_the_robot_closing_the_connection_is_seen_without_scanning_proc(
    monkeypatch: pytest.MonkeyPatch, family: int, host: str
) -> None:
    try:
        client, robot_end, port = _connected_pair(family, host)
    except OSError as exc:  # no ::1 configured here
        pytest.skip(f"no loopback for {host}: {exc}")
    watch = None
    try:
        watch = ConnectionWatch(os.getpid(), port)
        assert [c.inode for c in watch.connections] == list(watch.inodes)
        assert len(watch.connections) == 1 and watch.connections[0].family == family
        assert watch.exact, "netlink sock_diag should answer on Linux"

        def no_scan(_port: int) -> dict[int, str]:
            raise AssertionError("the per-tick check scanned /proc/net/tcp")

        monkeypatch.setattr(tcp_watch, "tcp_states", no_scan)
        monkeypatch.setattr(tcp_watch, "tcp_connections", no_scan)
        assert not watch.closed()
        robot_end.close()  # the server goes away: FIN, our side leaves ESTABLISHED
        assert _wait_closed(watch)
    finally:
        client.close()
        robot_end.close()
        if watch is not None:
            watch.close()


def test_without_netlink_the_proc_scan_still_sees_the_loss(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def refused(self: object) -> None:
        raise PermissionError(1, "netlink refused in this sandbox")

    monkeypatch.setattr(tcp_watch.SockDiag, "__init__", refused)
    client, robot_end, port = _connected_pair(socket.AF_INET, "127.0.0.1")
    try:
        watch = ConnectionWatch(os.getpid(), port)
        assert not watch.exact and watch.inodes
        assert not watch.closed()
        robot_end.close()
        assert _wait_closed(watch)
    finally:
        client.close()
        robot_end.close()


def test_a_process_without_a_connection_is_never_reported_closed() -> None:
    watch = ConnectionWatch(os.getpid(), 1)  # nothing here talks to port 1
    assert not watch.connections and not watch.closed()


def test_one_late_netlink_reply_costs_one_proc_scan_not_every_later_tick(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A netlink reply later than its 50 ms (a loaded machine) used to switch the watch
    to a /proc scan on every tick for good (2.7 ms each, twice per tick on the FR3):
    now that check alone is a scan; only failures in a row give netlink up."""
    client, robot_end, port = _connected_pair(socket.AF_INET, "127.0.0.1")
    watch = ConnectionWatch(os.getpid(), port)
    try:
        assert watch.exact
        diag = watch._diag
        real_state = diag.state
        late = {"left": 1}

        def sometimes_late(connection):
            if late["left"]:
                late["left"] -= 1
                raise TimeoutError("timed out")  # what a 50 ms socket timeout raises
            return real_state(connection)

        monkeypatch.setattr(diag, "state", sometimes_late)
        scans = []
        real_scan = tcp_watch.tcp_states
        monkeypatch.setattr(tcp_watch, "tcp_states", lambda p: scans.append(p) or real_scan(p))
        assert not watch.closed() and len(scans) == 1  # the late check: one scan
        assert not watch.closed() and len(scans) == 1 and watch.exact  # netlink again
        late["left"] = tcp_watch.NETLINK_FAILURES_TO_GIVE_UP
        for _ in range(tcp_watch.NETLINK_FAILURES_TO_GIVE_UP):
            assert not watch.closed()
        assert not watch.exact  # failures in a row: netlink is given up, /proc it is
        robot_end.close()
        assert _wait_closed(watch)
    finally:
        client.close()
        robot_end.close()
        watch.close()

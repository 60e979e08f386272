"""Whether another process's TCP connection to the robot is still open (Linux /proc).

A robot process blocked in libfranka's ``readOnce`` cannot notice anything itself, and
libfranka only gives up after about a second without a state. When the robot end closes
the connection (the server dies, the robot reboots, FCI is switched off) the kernel
already knows: the socket leaves ESTABLISHED at once. This reads that from /proc, so
the control process sees such a loss within a poll instead of after the state-age
watchdog; a silent loss (a pulled cable) is still the watchdog's.
"""

from __future__ import annotations

import os
from pathlib import Path

ESTABLISHED = "01"


def socket_inodes(pid: int) -> set[int]:
    """Inodes of the sockets process ``pid`` holds open (empty where /proc is not)."""
    inodes: set[int] = set()
    fd_dir = Path(f"/proc/{pid}/fd")
    try:
        names = os.listdir(fd_dir)
    except OSError:
        return inodes
    for name in names:
        try:
            target = os.readlink(fd_dir / name)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(int(target[8:-1]))
    return inodes


def tcp_states(remote_port: int) -> dict[int, str]:
    """inode -> TCP state (hex, "01" established) of every connection to ``remote_port``."""
    states: dict[int, str] = {}
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) > 9 and int(fields[2].rsplit(":", 1)[1], 16) == remote_port:
                states[int(fields[9])] = fields[3]
    return states


class ConnectionWatch:
    """The TCP connections ``pid`` holds to ``remote_port``, found once, checked cheaply."""

    def __init__(self, pid: int, remote_port: int) -> None:
        self.remote_port = remote_port
        states = tcp_states(remote_port)
        self.inodes = {i for i in socket_inodes(pid) if states.get(i) == ESTABLISHED}

    def closed(self) -> bool:
        """True once any watched connection left ESTABLISHED (False if none was found)."""
        if not self.inodes:
            return False
        states = tcp_states(self.remote_port)
        return any(states.get(i) != ESTABLISHED for i in self.inodes)

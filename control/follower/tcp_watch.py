"""Whether another process's TCP connection to the robot is still open (Linux).

A robot process blocked in libfranka's ``readOnce`` cannot notice anything itself, and
libfranka only gives up after about a second without a state. When the robot end closes
the connection (the server dies, the robot reboots, FCI is switched off) the kernel
already knows: the socket leaves ESTABLISHED at once. This reads that from the kernel, so
the control process sees such a loss within a tick instead of after the state-age
watchdog; a silent loss (a pulled cable) is still the watchdog's.

How it asks matters, because the loop asks on every tick. Reading ``/proc/net/tcp``
walks the kernel's whole TCP hash table (262 144 buckets on a 24 GiB machine) and then
parses text in Python: 2.7 ms median, 4.6 ms p99 measured, and the FR3 adapter asked
twice per tick, so at 50 Hz a quarter of every period went to it and it showed up as
"leader read" time. The connection is therefore found once through /proc (its inode
among the robot process's sockets gives its addresses), and from then on checked with
one exact ``sock_diag`` lookup by its four-tuple: netlink's ``SOCK_DIAG_BY_FAMILY``
without ``NLM_F_DUMP`` finds that one socket through the hash, tens of microseconds, no
privileges needed. Where netlink is refused (a sandbox), the /proc scan is the fallback.
"""

from __future__ import annotations

import os
import socket
import struct
import sys
from dataclasses import dataclass
from pathlib import Path

ESTABLISHED = "01"
_TCP_ESTABLISHED = 1
#: Netlink lookups that fail in a row before the watch stops asking netlink for good:
#: one failure (a reply later than the socket's 50 ms, on a loaded machine) is answered
#: by one /proc scan, not by a scan on every tick for the rest of the session.
NETLINK_FAILURES_TO_GIVE_UP = 3

# linux/netlink.h, linux/sock_diag.h, linux/inet_diag.h
_NETLINK_SOCK_DIAG = 4
_SOCK_DIAG_BY_FAMILY = 20
_NLM_F_REQUEST = 0x1
_NLMSG_ERROR = 2
_NLMSGHDR = struct.Struct("=IHHII")
#: inet_diag_req_v2: family, protocol, ext, pad, states; then inet_diag_sockid:
#: sport, dport (network order), src[16], dst[16], interface, cookie (two u32).
_REQ = struct.Struct("=BBBBI")
_SOCKID = struct.Struct("!HH16s16s")
_SOCKID_TAIL = struct.Struct("=III")
_NO_COOKIE = 0xFFFFFFFF
#: inet_diag_msg's head: family, state, timer, retrans.
_MSG_HEAD = struct.Struct("=BBBB")


def socket_inodes(pid: int) -> dict[int, int]:
    """Inode -> fd number of the sockets process ``pid`` holds (empty where /proc is not)."""
    inodes: dict[int, int] = {}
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
            inodes[int(target[8:-1])] = int(name)
    return inodes


@dataclass(frozen=True)
class TcpConnection:
    """One TCP connection as /proc/net/tcp{,6} lists it."""

    family: int  # socket.AF_INET or AF_INET6
    local: bytes  # address, network order (4 or 16 bytes)
    local_port: int
    remote: bytes
    remote_port: int
    state: str  # hex, "01" established
    inode: int


def _proc_address(field: str) -> tuple[bytes, int]:
    """``0100007F:A3F2`` -> (b"\\x7f\\0\\0\\x01", 41970): /proc prints each 32-bit word of
    the address as the host reads it, the port as a number."""
    address, port = field.rsplit(":", 1)
    words = [int(address[i : i + 8], 16) for i in range(0, len(address), 8)]
    return b"".join(struct.pack("=I", w) for w in words), int(port, 16)


def tcp_connections(remote_port: int) -> list[TcpConnection]:
    """Every TCP connection to ``remote_port`` (a full scan of /proc: slow, see above)."""
    found: list[TcpConnection] = []
    for table, family in (("/proc/net/tcp", socket.AF_INET), ("/proc/net/tcp6", socket.AF_INET6)):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) <= 9:
                continue
            remote, port = _proc_address(fields[2])
            if port != remote_port:
                continue
            local, local_port = _proc_address(fields[1])
            found.append(
                TcpConnection(family, local, local_port, remote, port, fields[3], int(fields[9]))
            )
    return found


def tcp_states(remote_port: int) -> dict[int, str]:
    """inode -> TCP state (hex, "01" established) of every connection to ``remote_port``."""
    return {c.inode: c.state for c in tcp_connections(remote_port)}


class SockDiag:
    """Exact lookups of one TCP socket's state through netlink ``sock_diag``."""

    def __init__(self) -> None:
        self._sock = socket.socket(socket.AF_NETLINK, socket.SOCK_DGRAM, _NETLINK_SOCK_DIAG)
        self._sock.settimeout(0.05)  # the kernel answers at once; never hang a tick
        self._seq = 0

    def close(self) -> None:
        self._sock.close()

    def state(self, connection: TcpConnection) -> int | None:
        """The socket's TCP state number (1 established), or None once it is gone."""
        self._seq += 1
        pad = b"\0" * (16 - len(connection.local))
        body = (
            _REQ.pack(connection.family, socket.IPPROTO_TCP, 0, 0, 0xFFFFFFFF)
            + _SOCKID.pack(
                connection.local_port,
                connection.remote_port,
                connection.local + pad,
                connection.remote + pad,
            )
            + _SOCKID_TAIL.pack(0, _NO_COOKIE, _NO_COOKIE)
        )
        header = _NLMSGHDR.pack(
            _NLMSGHDR.size + len(body), _SOCK_DIAG_BY_FAMILY, _NLM_F_REQUEST, self._seq, 0
        )
        self._sock.send(header + body)
        while True:
            reply = self._sock.recv(8192)
            _, kind, _, seq, _ = _NLMSGHDR.unpack_from(reply)
            if seq != self._seq:
                continue  # an answer to an earlier request that timed out
            if kind == _NLMSG_ERROR:
                (errno,) = struct.unpack_from("=i", reply, _NLMSGHDR.size)
                if -errno == 2:  # ENOENT: no such socket any more
                    return None
                raise OSError(-errno, os.strerror(-errno))
            _, state, _, _ = _MSG_HEAD.unpack_from(reply, _NLMSGHDR.size)
            return int(state)


class ConnectionWatch:
    """The TCP connections ``pid`` holds to ``remote_port``, found once, checked cheaply."""

    def __init__(self, pid: int, remote_port: int) -> None:
        self.remote_port = remote_port
        inodes = socket_inodes(pid)
        self.connections = [
            c for c in tcp_connections(remote_port) if c.inode in inodes and c.state == ESTABLISHED
        ]
        self.inodes = {c.inode for c in self.connections}
        self._diag: SockDiag | None = None
        #: Netlink lookups that failed in a row (see NETLINK_FAILURES_TO_GIVE_UP).
        self.netlink_failures = 0
        if self.connections and sys.platform.startswith("linux"):
            try:
                self._diag = SockDiag()
                # Each connection /proc just listed as established must be found so: a
                # kernel without the TCP diag handler also answers ENOENT, which would
                # otherwise read as "closed" on every tick.
                if any(self._diag.state(c) != _TCP_ESTABLISHED for c in self.connections):
                    self.close()
            except OSError:  # netlink refused here: the /proc scan it is
                self.close()

    @property
    def exact(self) -> bool:
        """Whether checks are exact netlink lookups (else full /proc scans)."""
        return self._diag is not None

    def closed(self) -> bool:
        """True once any watched connection left ESTABLISHED (False if none was found)."""
        if not self.connections:
            return False
        if self._diag is not None:
            try:
                closed = any(self._diag.state(c) != _TCP_ESTABLISHED for c in self.connections)
            except OSError:  # this check is answered by /proc; netlink is asked again next
                self.netlink_failures += 1
                if self.netlink_failures >= NETLINK_FAILURES_TO_GIVE_UP:
                    self.close()
            else:
                self.netlink_failures = 0
                return closed
        states = tcp_states(self.remote_port)
        return any(states.get(i) != ESTABLISHED for i in self.inodes)

    def close(self) -> None:
        if self._diag is not None:
            self._diag.close()
            self._diag = None

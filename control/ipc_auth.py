"""CURVE keys of the command channel: only a holder of the client key may command the rig.

Before this, any local process could send ``engage``, ``estop`` or ``shutdown`` to
``tcp://127.0.0.1:5560``. Now the control process serves its REP socket as a ZeroMQ CURVE
server and a ZAP handler admits exactly one client public key. Both key pairs live in a
directory the control process creates ``0700`` with secret files ``0600`` at start (kept
across restarts, so a client that loaded them keeps working). Whoever can read that
directory — the same Unix user, i.e. the web process it was started by — can command
the rig; other users on the machine cannot. A directory readable by others is refused
rather than trusted. Telemetry (PUB) stays unauthenticated: it reveals joint states, it
cannot move anything (docs/security.md).
"""

from __future__ import annotations

import os
import stat
from dataclasses import dataclass
from pathlib import Path

import zmq

#: Default place of the keys, inside the control process's data directory.
KEYS_DIRNAME = "control_keys"
_FILES = ("server.public", "server.secret", "client.public", "client.secret")


class ControlKeyError(RuntimeError):
    """The key directory is missing, incomplete or readable by other users."""


@dataclass(frozen=True)
class ControlKeys:
    """Both CURVE key pairs (Z85 bytes)."""

    server_public: bytes
    server_secret: bytes
    client_public: bytes
    client_secret: bytes


def _write_private(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.unlink(missing_ok=True)
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        os.write(fd, data)
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)


def _check_private(path: Path) -> None:
    mode = path.stat().st_mode
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ControlKeyError(
            f"{path} is accessible to other users (mode {stat.S_IMODE(mode):o}); "
            "it must be 0700 (directory) / 0600 (files)"
        )


def ensure_keys(keys_dir: str | Path) -> ControlKeys:
    """Load the key pairs from ``keys_dir``, creating the directory (0700) and keys if absent."""
    directory = Path(keys_dir)
    directory.mkdir(mode=0o700, parents=True, exist_ok=True)
    os.chmod(directory, 0o700)
    if not all((directory / name).is_file() for name in _FILES):
        server_public, server_secret = zmq.curve_keypair()
        client_public, client_secret = zmq.curve_keypair()
        for name, data in zip(
            _FILES, (server_public, server_secret, client_public, client_secret), strict=True
        ):
            _write_private(directory / name, data)
    return load_keys(directory)


def load_keys(keys_dir: str | Path) -> ControlKeys:
    """Read the key pairs; refuses a directory or file other users could read."""
    directory = Path(keys_dir)
    if not directory.is_dir():
        raise ControlKeyError(
            f"no control keys at {directory}: start the control process first "
            "(it writes them), or pass its --keys-dir"
        )
    _check_private(directory)
    values = []
    for name in _FILES:
        path = directory / name
        if not path.is_file():
            raise ControlKeyError(f"control key file {path} is missing")
        _check_private(path)
        data = path.read_bytes().strip()
        if len(data) != 40:
            raise ControlKeyError(f"control key file {path} is not a Z85 CURVE key")
        values.append(data)
    return ControlKeys(*values)

"""ZeroMQ + msgpack interface of the control process: commands in, telemetry out.

Only the control process touches the hardware (docs/architecture.md, "The layers"). Others talk to it
through two sockets: a command channel (REQ clients, a ROUTER server: one reply per
request, typed here; an e-stop is never queued behind a slow command) and
a PUB telemetry stream at the control rate. What crosses them is typed in
``control/messages.py``; this module only moves it. msgpack carries plain lists and scalars —
never pickle, which would let whoever reaches the socket run code in the robot's owner.
PUB never blocks the loop: with a small send high-water mark, ZeroMQ drops samples for a
slow subscriber instead of waiting for it.
"""

from __future__ import annotations

import contextlib
import os
import queue
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, TypeVar

import msgpack
import numpy as np
import zmq

from gelloforce.control.ipc_auth import ControlKeys, ensure_keys, load_keys
from gelloforce.control.messages import (
    ClearEstop,
    Command,
    CompensationReply,
    ControllerReply,
    ControlStatus,
    DiscardEpisode,
    Disengage,
    Engage,
    Engagement,
    EpisodeDiscarded,
    EpisodeOpened,
    EpisodeWritten,
    Estop,
    EstopLatch,
    GainReply,
    HandTargetReply,
    Recover,
    Recovery,
    Reply,
    ResetTask,
    SetCompensation,
    SetController,
    SetHandTarget,
    SetKf,
    Shutdown,
    StartEpisode,
    Status,
    StopEpisode,
    Stopping,
    TaskReset,
    Telemetry,
    command_timeout_s,
    decode_command,
)

if TYPE_CHECKING:
    import logging

    from zmq.auth.thread import ThreadAuthenticator

R = TypeVar("R")

#: Commands answered per second at most (sustained / at once); more get an error reply.
MAX_COMMAND_RATE_HZ = 200.0
COMMAND_BURST = 50
#: The longest the command socket's thread sleeps with nothing to do. It wakes at once
#: for a request, a reply the worker finished or ``stop`` (a pipe it polls beside the
#: socket), so this only bounds a wake-up that could be lost, not a reply's delay: the
#: thread shares the control process's GIL with the loop and used to wake every 10 ms.
SERVE_IDLE_POLL_MS = 1000
#: How long closing the command socket may take to deliver replies still queued.
CLOSE_LINGER_MS = 200


@dataclass(frozen=True)
class ControlEndpoints:
    """Where the control process listens (command REP) and publishes (telemetry PUB)."""

    command: str = "tcp://127.0.0.1:5560"
    telemetry: str = "tcp://127.0.0.1:5561"
    keys_dir: str | None = None
    """CURVE keys of the command channel (``control/ipc_auth.py``); None: no authentication."""


#: Added to a command's own time allowance for its reply's way back (a loaded machine).
REPLY_MARGIN_S = 1.0


class ControlError(RuntimeError):
    """The control process refused a command; the message is its reason."""


class ControlTimeout(ControlError):
    """The control process did not answer in time (not running, or stuck)."""


def _plain(value: object) -> object:
    """numpy arrays and scalars -> lists and floats, recursively, for msgpack."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def pack(message: Mapping[str, object]) -> bytes:
    return msgpack.packb(_plain(message), use_bin_type=True)


def unpack(data: bytes) -> dict[str, object]:
    message = msgpack.unpackb(data, raw=False, strict_map_key=True)
    if not isinstance(message, dict):
        raise ValueError("message is not a map")
    return message


class CommandServer:
    """The command socket, served on threads of its own; each request is answered by
    ``handler``.

    ``handler(command) -> reply`` gets the decoded :class:`~control.messages.Command`
    and answers with its reply dataclass (``to_wire``'d here); the control process makes
    it hand the work to the loop thread (``TeleopLoop.submit``), so state only changes
    between ticks. Exceptions become ``{"ok": False, "error": str}`` replies.

    Commands are carried out one at a time, in order, on a worker thread; an *urgent*
    one (:attr:`Command.urgent`: the e-stop, disengage, status) is carried out at once
    on the socket's thread, even while the worker waits on a slow one (an episode being
    written out, up to ``StopEpisode.timeout_s``; a robot's error recovery). The socket
    is a ROUTER, so that replies can leave in the order commands finish: each client
    (a REQ socket) still gets one reply per request, and the e-stop of a client of its
    own never queues behind another client's slow command.

    With ``keys_dir`` the socket is a CURVE server that admits only the client key kept
    there (``control/ipc_auth.py``); a peer without it never completes the handshake,
    so its requests never reach ``handler``. Commands beyond ``max_rate_hz`` (after a
    ``burst``) are answered with an error instead of being queued onto the loop.
    """

    def __init__(
        self,
        endpoint: str,
        handler: Callable[[Command[object]], Reply | ControlStatus],
        context: zmq.Context[zmq.Socket[bytes]] | None = None,
        keys_dir: str | None = None,
        max_rate_hz: float = MAX_COMMAND_RATE_HZ,
        burst: int = COMMAND_BURST,
    ) -> None:
        self.endpoint = endpoint
        self.handler = handler
        self._auth = None
        keys = ensure_keys(keys_dir) if keys_dir is not None else None
        if keys is not None:
            # A context of its own: the ZAP handler then judges this socket only.
            self._context = zmq.Context()
            self._auth = _start_authenticator(self._context, keys)
        else:
            self._context = context or zmq.Context.instance()
        self._socket = self._context.socket(zmq.ROUTER)
        self._socket.setsockopt(zmq.LINGER, 0)
        if keys is not None:
            self._socket.curve_secretkey = keys.server_secret
            self._socket.curve_publickey = keys.server_public
            self._socket.curve_server = True
        self._socket.bind(endpoint)
        self._limiter = _RateLimiter(max_rate_hz, burst)
        self._stop = threading.Event()
        #: (envelope, command) for the worker; None wakes it to stop.
        self._work: queue.SimpleQueue[tuple[list[bytes], Command[object]] | None] = (
            queue.SimpleQueue()
        )
        #: (envelope, reply) the worker finished, sent by the socket's thread (a ZeroMQ
        #: socket is used by one thread only).
        self._done: queue.SimpleQueue[tuple[list[bytes], dict[str, object]]] = queue.SimpleQueue()
        #: Written (a byte) when a reply is in ``_done`` or ``stop`` begins: the socket's
        #: thread polls its read end, so it never has to wake on a timer to look.
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        #: Times the socket's thread woke up (requests, replies, stop, idle timeouts):
        #: what an idle server costs the process it shares a GIL with.
        self.wakeups = 0
        self._thread = threading.Thread(target=self._serve, name="control-commands", daemon=True)
        self._worker = threading.Thread(
            target=self._work_through, name="control-command-worker", daemon=True
        )

    def start(self) -> None:
        self._worker.start()
        self._thread.start()

    def _answer(self, command: Command[object]) -> dict[str, object]:
        try:
            return {"ok": True, **self.handler(command).to_wire()}
        except Exception as exc:  # every failure is answered, never raised here
            return {"ok": False, "error": str(exc) or type(exc).__name__}

    def _serve(self) -> None:
        poller = zmq.Poller()
        poller.register(self._socket, zmq.POLLIN)
        poller.register(self._wake_r, zmq.POLLIN)
        while not self._stop.is_set():
            self._send_finished()
            events = dict(poller.poll(SERVE_IDLE_POLL_MS))
            self.wakeups += 1
            if self._wake_r in events:
                self._drain_wake()
            if self._socket not in events:
                continue
            *envelope, data = self._socket.recv_multipart()
            try:
                if not self._limiter.allow():
                    raise RuntimeError(
                        f"too many commands: at most {self._limiter.rate_hz:g} per second"
                    )
                command = decode_command(unpack(data))
            except Exception as exc:  # every failure is answered, never raised here
                self._send(envelope, {"ok": False, "error": str(exc) or type(exc).__name__})
                continue
            if command.urgent:
                self._send(envelope, self._answer(command))
            else:
                self._work.put((envelope, command))

    def _work_through(self) -> None:
        while (item := self._work.get()) is not None:
            envelope, command = item
            self._done.put((envelope, self._answer(command)))
            self._wake()

    def _wake(self) -> None:
        # A full pipe already holds a wake-up the thread has not read: nothing is lost.
        with contextlib.suppress(BlockingIOError, OSError):
            os.write(self._wake_w, b"x")

    def _drain_wake(self) -> None:
        with contextlib.suppress(BlockingIOError, OSError):
            while os.read(self._wake_r, 4096):
                pass

    def _send_finished(self) -> None:
        while True:
            try:
                envelope, reply = self._done.get_nowait()
            except queue.Empty:
                return
            self._send(envelope, reply)

    def _send(self, envelope: list[bytes], reply: dict[str, object]) -> None:
        # A client that went away takes its reply with it (ROUTER drops unroutable ones).
        self._socket.send_multipart([*envelope, pack(reply)])

    def stop(self) -> None:
        self._work.put(None)
        if self._worker.is_alive():  # a command being finished (shutdown's own) gets...
            self._worker.join(timeout=2)
        self._stop.set()
        self._wake()
        if self._thread.is_alive():
            self._thread.join(timeout=2)
        if not self._thread.is_alive():  # ...its reply sent: the socket is this thread's now
            self._send_finished()
            self._socket.close(linger=CLOSE_LINGER_MS)
        else:
            self._socket.close(0)
        if not self._thread.is_alive():  # a thread still in poll keeps its descriptor
            for fd in (self._wake_r, self._wake_w):
                with contextlib.suppress(OSError):
                    os.close(fd)
        if self._auth is not None:
            self._auth.stop()
            self._context.term()


class _RateLimiter:
    """Token bucket: ``burst`` commands at once, ``rate_hz`` sustained."""

    def __init__(self, rate_hz: float, burst: int) -> None:
        self.rate_hz = rate_hz
        self.burst = burst
        self._tokens = float(burst)
        self._last = time.monotonic()

    def allow(self) -> bool:
        now = time.monotonic()
        self._tokens = min(self.burst, self._tokens + (now - self._last) * self.rate_hz)
        self._last = now
        if self._tokens < 1.0:
            return False
        self._tokens -= 1.0
        return True


class _OneClientKey:
    """ZAP credentials provider admitting exactly the client key of the key directory."""

    def __init__(self, client_public: bytes) -> None:
        self.client_public = client_public

    def callback(self, domain: str, key: bytes) -> bool:
        return key == self.client_public


def _start_authenticator(
    context: zmq.Context[zmq.Socket[bytes]], keys: ControlKeys
) -> ThreadAuthenticator:
    from zmq.auth.thread import ThreadAuthenticator

    auth = ThreadAuthenticator(context, log=_quiet_log())
    auth.start()
    auth.configure_curve_callback("*", credentials_provider=_OneClientKey(keys.client_public))
    return auth


def _quiet_log() -> logging.Logger:
    import logging

    log = logging.getLogger("gelloforce.control.ipc.auth")
    log.setLevel(logging.WARNING)
    return log


class TelemetryPublisher:
    """PUB socket; ``publish`` never blocks (samples are dropped for slow peers)."""

    def __init__(
        self, endpoint: str, context: zmq.Context[zmq.Socket[bytes]] | None = None, hwm: int = 100
    ) -> None:
        self._socket = (context or zmq.Context.instance()).socket(zmq.PUB)
        self._socket.setsockopt(zmq.SNDHWM, hwm)
        self._socket.setsockopt(zmq.LINGER, 0)
        self._socket.bind(endpoint)
        self.dropped = 0

    def publish(self, sample: Telemetry) -> None:
        try:
            self._socket.send(pack(sample.to_wire()), flags=zmq.NOBLOCK)
        except zmq.Again:
            self.dropped += 1

    def close(self) -> None:
        self._socket.close(0)


class TelemetrySubscriber:
    """SUB socket for the telemetry stream; ``recv`` returns None on timeout.

    A sample that does not decode raises :class:`~control.messages.MessageError`
    (a control process of another version, or something else on the port).

    Args:
        conflate: keep only the newest sample (for viewers); leave False to get every
            tick (for a plot or a benchmark that counts samples).
    """

    def __init__(
        self,
        endpoint: str,
        conflate: bool = False,
        context: zmq.Context[zmq.Socket[bytes]] | None = None,
    ) -> None:
        self._socket = (context or zmq.Context.instance()).socket(zmq.SUB)
        if conflate:
            self._socket.setsockopt(zmq.CONFLATE, 1)
        self._socket.setsockopt(zmq.RCVHWM, 1000)
        self._socket.setsockopt(zmq.LINGER, 0)
        self._socket.setsockopt(zmq.SUBSCRIBE, b"")
        self._socket.connect(endpoint)

    def recv(self, timeout_s: float = 0.1) -> Telemetry | None:
        if not self._socket.poll(int(timeout_s * 1000)):
            return None
        return Telemetry.from_wire(unpack(self._socket.recv()))

    def close(self) -> None:
        self._socket.close(0)

    def __enter__(self) -> TelemetrySubscriber:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ControlClient:
    """Typed client of the control process (REQ socket, rebuilt after a timeout).

    A REQ socket that lost its reply is stuck in the "expecting recv" state; ZeroMQ's
    "lazy pirate" answer is to close it and open a new one, which is what we do, so one
    missed reply (a restarting control process) never wedges the web app.
    """

    def __init__(self, endpoints: ControlEndpoints | None = None, timeout_s: float = 1.0) -> None:
        self.endpoints = endpoints or ControlEndpoints()
        self.timeout_s = timeout_s
        self._context: zmq.Context[zmq.Socket[bytes]] = zmq.Context.instance()
        self._socket: zmq.Socket[bytes] | None = None
        self._lock = threading.Lock()

    def _connect(self) -> zmq.Socket[bytes]:
        if self._socket is None:
            sock = self._context.socket(zmq.REQ)
            sock.setsockopt(zmq.LINGER, 0)
            if self.endpoints.keys_dir is not None:
                keys = load_keys(self.endpoints.keys_dir)
                sock.curve_serverkey = keys.server_public
                sock.curve_publickey = keys.client_public
                sock.curve_secretkey = keys.client_secret
            sock.connect(self.endpoints.command)
            self._socket = sock
        return self._socket

    def reply_timeout_s(self, command: Command[object]) -> float:
        """How long to wait for ``command``'s reply: as long as the control process may
        take to carry it out (:func:`~gelloforce.control.messages.command_timeout_s`: its
        own :attr:`Command.timeout_s`, else the 2 s it gives the loop) plus a margin for
        the reply's way back, and never less than this client's timeout. Giving up
        sooner would report a failure for a command that then succeeds (an episode
        "not started" that is being recorded). An urgent command without a time of its
        own (status, e-stop) waits this client's timeout only: a control process that
        does not answer one is seen as not answering that quickly."""
        if command.urgent and command.timeout_s is None:
            return self.timeout_s
        return max(self.timeout_s, command_timeout_s(command) + REPLY_MARGIN_S)

    def request(self, command: Command[R]) -> R:
        """Send one command; its typed reply (ControlError if refused, ControlTimeout if
        unanswered, MessageError if the reply does not match the command's reply type)."""
        wait_s = self.reply_timeout_s(command)
        with self._lock:
            sock = self._connect()
            deadline = time.monotonic() + wait_s
            # A socket whose connection was refused (e.g. a key the server rejects) has
            # nowhere to queue the request until it reconnects: without a send timeout,
            # waiting for that could be waiting forever.
            sock.setsockopt(zmq.SNDTIMEO, max(1, int(wait_s * 1000)))
            try:
                sock.send(pack(command.to_wire()))
                left_ms = max(0, int((deadline - time.monotonic()) * 1000))
                answered = bool(sock.poll(left_ms))
            except zmq.Again:
                answered = False
            if not answered:
                sock.close(0)
                self._socket = None
                raise ControlTimeout(
                    f"control process at {self.endpoints.command} did not answer "
                    f"{command.command!r} within {wait_s:.1f} s"
                )
            reply = unpack(sock.recv())
        if not reply.pop("ok", False):
            raise ControlError(reply.get("error", "refused"))
        return command.decode_reply(reply)

    # One method per command, for callers that hold a client (tests, benchmarks, tools);
    # the web app sends the command objects themselves (``ControlSupervisor.call``).
    def status(self) -> ControlStatus:
        return self.request(Status())

    def engage(self) -> Engagement:
        return self.request(Engage())

    def disengage(self) -> Engagement:
        return self.request(Disengage())

    def estop(self) -> EstopLatch:
        return self.request(Estop())

    def clear_estop(self) -> EstopLatch:
        return self.request(ClearEstop())

    def recover(self) -> Recovery:
        """After a robot fault: the robot's error recovery, then the loop's fault cleared."""
        return self.request(Recover())

    def set_controller(self, name: str) -> ControllerReply:
        return self.request(SetController(name=name))

    def set_kf(self, k_f: float) -> GainReply:
        return self.request(SetKf(k_f=float(k_f)))

    def set_compensation(self, on: bool) -> CompensationReply:
        """Leader compensation (gravity, friction, limits; issue 17) on or off."""
        return self.request(SetCompensation(on=bool(on)))

    def set_hand_target(self, q_rad: list[float], gripper: float) -> HandTargetReply:
        return self.request(SetHandTarget(q_rad=[float(x) for x in q_rad], gripper=float(gripper)))

    def reset_task(self, seed: int | None = None) -> TaskReset:
        return self.request(ResetTask(seed=seed))

    def start_episode(
        self, out_dir: str, metadata: dict[str, object] | None = None
    ) -> EpisodeOpened:
        return self.request(StartEpisode(out_dir=str(out_dir), metadata=metadata or {}))

    def stop_episode(self, success: bool | None = None) -> EpisodeWritten:
        return self.request(StopEpisode(success=success))

    def discard_episode(self) -> EpisodeDiscarded:
        return self.request(DiscardEpisode())

    def shutdown(self) -> Stopping:
        return self.request(Shutdown())

    def close(self) -> None:
        with self._lock:
            if self._socket is not None:
                self._socket.close(0)
                self._socket = None

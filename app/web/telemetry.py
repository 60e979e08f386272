"""Fan-out of control telemetry to browsers through bounded per-client queues.

The control process publishes every tick on a ZeroMQ PUB socket, which never blocks the
publisher (a slow subscriber's messages are dropped at the high-water mark). In here, one
reader task receives those samples and offers each to every client queue; a full queue
drops its *oldest* sample, so a stuck browser only ever sees stale-but-bounded data and
never slows the reader, the other clients or the control loop.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

from gelloforce.control.messages import MessageError, Telemetry

log = logging.getLogger(__name__)


@dataclass
class ClientQueue:
    """One subscriber (a websocket, the 3D viewer, a benchmark client)."""

    queue: asyncio.Queue[Telemetry]
    dropped: int = 0
    """Samples discarded because this client fell behind."""
    delivered: int = 0

    def offer(self, sample: Telemetry) -> None:
        """Enqueue without ever waiting; drop the oldest sample when full."""
        if self.queue.full():
            with contextlib.suppress(asyncio.QueueEmpty):
                self.queue.get_nowait()
                self.dropped += 1
        self.queue.put_nowait(sample)
        self.delivered += 1


@dataclass
class TelemetryHub:
    """Latest sample plus a set of bounded client queues; all methods run on the event loop."""

    queue_size: int = 64
    clients: set[int] = field(default_factory=set)
    latest: Telemetry | None = None
    received: int = 0
    _queues: dict[int, ClientQueue] = field(default_factory=dict)
    _listeners: list[Callable[[Telemetry], None]] = field(default_factory=list)

    def subscribe(self) -> ClientQueue:
        client = ClientQueue(asyncio.Queue(maxsize=self.queue_size))
        self._queues[id(client)] = client
        return client

    def unsubscribe(self, client: ClientQueue) -> None:
        self._queues.pop(id(client), None)

    def add_listener(self, callback: Callable[[Telemetry], None]) -> None:
        """A synchronous consumer of the latest sample (the 3D viewer keeps only the newest)."""
        self._listeners.append(callback)

    @property
    def client_count(self) -> int:
        return len(self._queues)

    def publish(self, sample: Telemetry) -> None:
        self.latest = sample
        self.received += 1
        for client in list(self._queues.values()):
            client.offer(sample)
        for callback in self._listeners:
            try:
                callback(sample)
            except Exception:  # a viewer bug must not stop telemetry for everyone
                log.exception("telemetry listener failed")


class TelemetrySource(Protocol):
    """What :class:`TelemetryReader` reads from (``control.ipc.TelemetrySubscriber``)."""

    def recv(self, timeout_s: float = ...) -> Telemetry | None: ...

    def close(self) -> None: ...


class TelemetryReader:
    """Receive samples from the control process in a thread and publish them on the loop.

    ``make_subscriber()`` returns an object with ``recv(timeout_s) -> Telemetry | None`` and
    ``close()`` (``control.ipc.TelemetrySubscriber``). The ZeroMQ socket lives and dies in
    this one thread (ZeroMQ sockets are not thread-safe); samples cross to the event loop
    with ``call_soon_threadsafe``, which never blocks the reader. The subscriber is rebuilt
    after an error (e.g. while the control process restarts).
    """

    def __init__(
        self,
        hub: TelemetryHub,
        loop: asyncio.AbstractEventLoop,
        make_subscriber: Callable[[], TelemetrySource],
        poll_timeout_s: float = 0.1,
    ) -> None:
        self._hub = hub
        self._loop = loop
        self._make_subscriber = make_subscriber
        self._poll_timeout_s = poll_timeout_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="telemetry-reader", daemon=True)
        self._mismatches: set[str] = set()
        self.rejected = 0
        """Samples that did not match :class:`~control.messages.Telemetry`."""

    def _report_mismatch(self, reason: str) -> None:
        self.rejected += 1
        if reason not in self._mismatches and len(self._mismatches) < 20:
            self._mismatches.add(reason)
            log.error("telemetry sample rejected: %s", reason)

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        self._stop.set()
        self._thread.join(timeout_s)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                sub = self._make_subscriber()
            except Exception as exc:  # retried; the endpoint may not exist yet
                log.debug("telemetry subscriber not ready: %s", exc)
                self._stop.wait(1.0)
                continue
            try:
                while not self._stop.is_set():
                    try:
                        sample = sub.recv(timeout_s=self._poll_timeout_s)
                    except MessageError as exc:
                        # Another version of the control process: say what differs, once
                        # per kind of difference, and keep reading the rest.
                        self._report_mismatch(str(exc))
                        continue
                    if sample is not None:
                        self._loop.call_soon_threadsafe(self._hub.publish, sample)
            except RuntimeError:
                return  # the event loop closed under us: the app is shutting down
            except Exception:
                log.exception("telemetry receive failed; reconnecting")
                self._stop.wait(0.5)
            finally:
                with contextlib.suppress(Exception):
                    sub.close()

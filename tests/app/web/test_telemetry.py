"""Telemetry fan-out: bounded per-client queues and the ZeroMQ reader (app/web/telemetry.py)."""

from __future__ import annotations

import asyncio
import contextlib
import time

from gelloforce.app.web.telemetry import TelemetryHub, TelemetryReader
from tests.app.browser_support import free_port
from tests.control.message_samples import telemetry


def test_full_queue_drops_the_oldest_and_never_blocks() -> None:
    async def scenario() -> tuple[list[int], int, int]:
        hub = TelemetryHub(queue_size=3)
        stuck, live = hub.subscribe(), hub.subscribe()
        got = []
        for tick in range(10):
            hub.publish(telemetry(tick))  # never awaits, whatever the clients do
            got.append((await live.queue.get()).tick)
        kept = [stuck.queue.get_nowait().tick for _ in range(stuck.queue.qsize())]
        return kept, stuck.dropped, len(got)

    kept, dropped, live_count = asyncio.run(scenario())
    assert kept == [7, 8, 9] and dropped == 7  # the stuck client only holds the newest
    assert live_count == 10  # the other client got everything


def test_unsubscribed_clients_get_nothing_and_listeners_survive_errors() -> None:
    async def scenario() -> tuple[int, int, list[int]]:
        hub = TelemetryHub(queue_size=4)
        client = hub.subscribe()
        hub.unsubscribe(client)
        seen: list[int] = []
        hub.add_listener(lambda s: 1 / 0)  # a broken viewer must not stop the others
        hub.add_listener(lambda s: seen.append(s.tick))
        hub.publish(telemetry(1))
        return client.queue.qsize(), hub.client_count, seen

    assert asyncio.run(scenario()) == (0, 0, [1])


def test_reader_moves_samples_from_the_real_publisher_to_the_hub() -> None:
    from gelloforce.control.ipc import TelemetryPublisher, TelemetrySubscriber

    endpoint = f"tcp://127.0.0.1:{free_port()}"
    publisher = TelemetryPublisher(endpoint)

    async def scenario() -> list[int]:
        hub = TelemetryHub(queue_size=100)
        client = hub.subscribe()
        reader = TelemetryReader(
            hub, asyncio.get_running_loop(), lambda: TelemetrySubscriber(endpoint)
        )
        reader.start()
        try:
            ticks: list[int] = []
            deadline = time.monotonic() + 20
            tick = 0
            while len(ticks) < 5 and time.monotonic() < deadline:
                publisher.publish(telemetry(tick))  # slow-joiner: keep sending
                tick += 1
                with contextlib.suppress(TimeoutError):
                    ticks.append((await asyncio.wait_for(client.queue.get(), 0.05)).tick)
            return ticks
        finally:
            await asyncio.to_thread(reader.stop)

    try:
        ticks = asyncio.run(scenario())
    finally:
        publisher.close()
    assert len(ticks) == 5 and ticks == sorted(ticks)


def test_reader_rejects_samples_of_another_schema_by_name_and_keeps_reading(caplog) -> None:
    """A control process of another version: its samples are refused, the log says which
    field differs, and matching samples still get through."""
    from gelloforce.control.ipc import TelemetryPublisher, TelemetrySubscriber, pack

    endpoint = f"tcp://127.0.0.1:{free_port()}"
    publisher = TelemetryPublisher(endpoint)
    old = {k: v for k, v in telemetry().to_wire().items() if k != "leader_goal_current_ma"}

    async def scenario() -> tuple[list[int], int]:
        hub = TelemetryHub(queue_size=100)
        client = hub.subscribe()
        reader = TelemetryReader(
            hub, asyncio.get_running_loop(), lambda: TelemetrySubscriber(endpoint)
        )
        reader.start()
        try:
            ticks: list[int] = []
            deadline = time.monotonic() + 20
            tick = 0
            while (len(ticks) < 3 or not reader.rejected) and time.monotonic() < deadline:
                publisher._socket.send(pack(old))  # the other version's sample
                publisher.publish(telemetry(tick))
                tick += 1
                with contextlib.suppress(TimeoutError):
                    ticks.append((await asyncio.wait_for(client.queue.get(), 0.05)).tick)
            return ticks, reader.rejected
        finally:
            await asyncio.to_thread(reader.stop)

    try:
        ticks, rejected = asyncio.run(scenario())
    finally:
        publisher.close()
    assert len(ticks) >= 3 and rejected >= 1
    assert "missing field 'leader_goal_current_ma'" in caplog.text

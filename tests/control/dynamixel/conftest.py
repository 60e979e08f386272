"""Virtual GELLO fixtures for driver tests: in-process port and a real pty."""

from __future__ import annotations

import pytest

from gelloforce.control.dynamixel.bus import DynamixelBus


@pytest.fixture
def gello():
    from gelloforce.sim.virtual_gello import VirtualGello, VirtualGelloConfig

    return VirtualGello(VirtualGelloConfig(baud_rate_bps=4_000_000))


@pytest.fixture
def inproc_bus(gello):
    from gelloforce.sim.transports import InProcessPort

    port = InProcessPort(gello)
    port.openPort()
    port.setBaudRate(4_000_000)
    return DynamixelBus(port, retries=2)


@pytest.fixture
def pty_bus(gello):
    from gelloforce.sim.transports import PtyTransport

    with PtyTransport(gello) as transport:
        bus = DynamixelBus.open(transport.device_path, baud_rate=4_000_000, retries=2)
        yield bus
        bus.close()


@pytest.fixture(params=["inproc", "pty"])
def bus(request):
    return request.getfixturevalue(f"{request.param}_bus")

"""The official SDK's port for tests that talk to a virtual GELLO over a real pty."""

from __future__ import annotations

import dynamixel_sdk as sdk

#: Extra time a pty reply may take (ms). The SDK allows 2 x its 16 ms USB latency timer
#: + 2 ms, enough for a servo that answers in microseconds; here the servo is a Python
#: thread (of this process or of a `gelloforce virtual-gello` beside it), which a loaded
#: two-core machine can keep off a core longer: a first ping timed out at that limit in
#: a CI run beside two trainings.
PTY_PATIENCE_MS = 250.0


class PatientPortHandler(sdk.PortHandler):
    """The SDK's port, unchanged but for a longer reply deadline: the protocol code and
    the packets are the SDK's own. A test that expects a timeout waits that much more."""

    def setPacketTimeout(self, packet_length: int) -> None:
        super().setPacketTimeout(packet_length)
        self.packet_timeout += PTY_PATIENCE_MS
